//! An IIO device through sysfs: find it under the configured root, set its
//! sampling frequency, trigger and timestamp clock, enable the scan
//! elements PNS uses, size and enable the kernel buffer, and open its
//! character device. Every failure names the file it concerns.
//!
//! The sequence is the one `iio_generic_buffer` (the kernel's tool) uses:
//! buffer off, configure, enable channels, set the length, buffer on. The
//! buffer goes on only when streaming starts ([`IioDevice::start`]), so a
//! pipeline that waits for its readers does not find stale samples; it is
//! switched off again when the device is dropped.

use super::LiveError;
use pns_acquisition_core::iio::{
    ChannelId, ChannelSpec, Decoder, DeviceAxes, Quantity, ScanLayout, ScanType,
};
use pns_config::IioDeviceSettings;
use std::fs::File;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::{Path, PathBuf};

fn shown(path: &Path) -> String {
    path.display().to_string()
}

/// Reads a sysfs attribute (trimmed).
pub(super) fn read_attr(path: &Path) -> Result<String, LiveError> {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_owned())
        .map_err(|source| LiveError::Io {
            path: shown(path),
            op: "read",
            source,
        })
}

/// Writes a sysfs attribute.
pub(super) fn write_attr(path: &Path, value: &str) -> Result<(), LiveError> {
    std::fs::write(path, value).map_err(|source| LiveError::Io {
        path: shown(path),
        op: "write",
        source,
    })
}

fn parse_attr<T: std::str::FromStr>(path: &Path, expected: &'static str) -> Result<T, LiveError> {
    let text = read_attr(path)?;
    text.parse::<T>().map_err(|_| LiveError::Malformed {
        path: shown(path),
        value: text,
        expected,
    })
}

/// Reads an optional number: None when the file does not exist.
fn optional_number(path: &Path) -> Result<Option<f64>, LiveError> {
    if !path.exists() {
        return Ok(None);
    }
    let v: f64 = parse_attr(path, "a number")?;
    if !v.is_finite() {
        return Err(LiveError::Malformed {
            path: shown(path),
            value: v.to_string(),
            expected: "a finite number",
        });
    }
    Ok(Some(v))
}

/// A device directory under the sysfs root and its `name`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Listed {
    /// `iio:deviceN`.
    pub dir_name: String,
    /// The `name` attribute.
    pub name: String,
    /// The directory.
    pub path: PathBuf,
}

/// Lists the IIO devices under `root`, sorted by directory name.
pub fn list(root: &Path) -> Result<Vec<Listed>, LiveError> {
    let entries = std::fs::read_dir(root).map_err(|source| LiveError::Io {
        path: shown(root),
        op: "list the IIO devices in",
        source,
    })?;
    let mut found = Vec::new();
    for entry in entries.flatten() {
        let dir_name = entry.file_name().to_string_lossy().into_owned();
        if !dir_name.starts_with("iio:device") {
            continue;
        }
        let path = entry.path();
        let name = read_attr(&path.join("name")).unwrap_or_default();
        found.push(Listed {
            dir_name,
            name,
            path,
        });
    }
    found.sort_by(|a, b| a.dir_name.cmp(&b.dir_name));
    Ok(found)
}

/// Finds the device a `[[live.iio.devices]]` entry names.
pub fn find(root: &Path, wanted: &str) -> Result<Listed, LiveError> {
    let listed = list(root)?;
    listed
        .iter()
        .find(|d| d.dir_name == wanted)
        .or_else(|| listed.iter().find(|d| d.name == wanted))
        .cloned()
        .ok_or_else(|| LiveError::NoDevice {
            name: wanted.to_owned(),
            root: shown(root),
            found: if listed.is_empty() {
                "none".to_owned()
            } else {
                listed
                    .iter()
                    .map(|d| format!("{} ({})", d.dir_name, d.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        })
}

/// A configured IIO device with its open character device.
#[derive(Debug)]
pub struct IioDevice {
    /// The sysfs directory.
    pub dir: PathBuf,
    /// The `name` attribute.
    pub name: String,
    /// The character device's path.
    pub char_path: PathBuf,
    /// The character device, opened non-blocking.
    pub file: File,
    /// Decodes its scans.
    pub decoder: Decoder,
    /// The sampling frequency read back, Hz (NaN when the device has none).
    pub rate_hz: f64,
    started: bool,
}

fn scale_or_offset(dir: &Path, id: &ChannelId, what: &str, default: f64) -> Result<f64, LiveError> {
    let own = dir.join(format!("{}_{what}", id.stem()));
    if let Some(v) = optional_number(&own)? {
        return Ok(v);
    }
    let shared = dir.join(format!("in_{}_{what}", id.quantity.name()));
    Ok(optional_number(&shared)?.unwrap_or(default))
}

fn channels(dir: &Path) -> Result<Vec<ChannelSpec>, LiveError> {
    let scan_dir = dir.join("scan_elements");
    let entries = std::fs::read_dir(&scan_dir).map_err(|source| LiveError::Io {
        path: shown(&scan_dir),
        op: "list the scan elements in",
        source,
    })?;
    let mut stems: Vec<String> = entries
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_string_lossy()
                .strip_suffix("_en")
                .map(str::to_owned)
        })
        .collect();
    stems.sort();
    let mut specs = Vec::new();
    for stem in stems {
        let en = scan_dir.join(format!("{stem}_en"));
        let Some(id) = ChannelId::from_stem(&stem) else {
            // A channel PNS does not use: keep it out of the scan.
            write_attr(&en, "0")?;
            continue;
        };
        write_attr(&en, "1")?;
        if read_attr(&en)? != "1" {
            tracing::warn!("{}: the driver refused to enable the channel", en.display());
            continue;
        }
        let index_path = scan_dir.join(format!("{stem}_index"));
        let index: u32 = parse_attr(&index_path, "a scan index (unsigned integer)")?;
        let type_path = scan_dir.join(format!("{stem}_type"));
        let scan_type =
            ScanType::parse(&read_attr(&type_path)?).map_err(|e| LiveError::Malformed {
                path: shown(&type_path),
                value: e.text.clone(),
                expected: "a scan type like le:s12/16>>4",
            })?;
        let (scale, offset) = if id.quantity == Quantity::Timestamp {
            (1.0, 0.0)
        } else {
            (
                scale_or_offset(dir, &id, "scale", 1.0)?,
                scale_or_offset(dir, &id, "offset", 0.0)?,
            )
        };
        specs.push(ChannelSpec {
            id,
            index,
            scan_type,
            scale,
            offset,
        });
    }
    Ok(specs)
}

fn axes(settings: &IioDeviceSettings) -> Result<DeviceAxes, LiveError> {
    use pns_acquisition_core::iio::AxisMap;
    let map = |key: &str, axes: &[String]| {
        AxisMap::parse(axes).map_err(|reason| {
            LiveError::Config(format!(
                "live.iio.devices {:?}: {key}: {reason}",
                settings.name
            ))
        })
    };
    Ok(DeviceAxes {
        accel: map("accel_axes", &settings.accel_axes)?,
        anglvel: map("anglvel_axes", &settings.anglvel_axes)?,
        magn: map("magn_axes", &settings.magn_axes)?,
    })
}

impl IioDevice {
    /// Finds and configures the device `settings` names under `root`;
    /// opens `<dev_dir>/<iio:deviceN>`. The buffer stays off until [`start`](Self::start).
    pub fn open(
        root: &Path,
        dev_dir: &Path,
        settings: &IioDeviceSettings,
        buffer_length: u32,
    ) -> Result<Self, LiveError> {
        let listed = find(root, &settings.name)?;
        let dir = listed.path.clone();
        let enable = dir.join("buffer").join("enable");
        if !enable.exists() {
            return Err(LiveError::Io {
                path: shown(&enable),
                op: "find (not a buffered IIO device?)",
                source: std::io::Error::from(std::io::ErrorKind::NotFound),
            });
        }
        // Channels, rate and trigger can only change while the buffer is off.
        write_attr(&enable, "0")?;
        if !settings.trigger.is_empty() {
            write_attr(
                &dir.join("trigger").join("current_trigger"),
                &settings.trigger,
            )?;
        }
        let freq_path = dir.join("sampling_frequency");
        if settings.sampling_frequency_hz > 0.0 {
            write_attr(&freq_path, &settings.sampling_frequency_hz.to_string())?;
        }
        let rate_hz = optional_number(&freq_path)?.unwrap_or(f64::NAN);
        // One clock for every device, immune to wall-clock steps.
        let clock = dir.join("current_timestamp_clock");
        if clock.exists() {
            write_attr(&clock, "monotonic\n")?;
        }
        let layout = ScanLayout::new(channels(&dir)?).map_err(|e| LiveError::Layout {
            path: shown(&dir.join("scan_elements")),
            reason: e.to_string(),
        })?;
        write_attr(
            &dir.join("buffer").join("length"),
            &buffer_length.to_string(),
        )?;
        let char_path = dev_dir.join(&listed.dir_name);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(nix::fcntl::OFlag::O_NONBLOCK.bits())
            .open(&char_path)
            .map_err(|source| LiveError::Io {
                path: shown(&char_path),
                op: "open",
                source,
            })?;
        Ok(Self {
            name: listed.name,
            dir,
            char_path,
            file,
            decoder: Decoder::new(layout, axes(settings)?),
            rate_hz,
            started: false,
        })
    }

    /// Switches the kernel buffer on: samples flow from now.
    pub fn start(&mut self) -> Result<(), LiveError> {
        if !self.started {
            write_attr(&self.dir.join("buffer").join("enable"), "1")?;
            self.started = true;
        }
        Ok(())
    }

    /// Human name for messages: `bmi160 (iio:device0)`.
    pub fn label(&self) -> String {
        format!(
            "{} ({})",
            self.name,
            self.dir
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        )
    }
}

impl Drop for IioDevice {
    fn drop(&mut self) {
        if self.started {
            let _ = write_attr(&self.dir.join("buffer").join("enable"), "0");
        }
    }
}
