//! A fake Linux IIO tree for tests: device directories as the kernel lays
//! them out under `/sys/bus/iio/devices` (name, sampling_frequency,
//! scan_elements/*_en|_index|_type, in_*_scale|_offset, buffer/enable|length,
//! current_timestamp_clock) and a regular file or FIFO standing in for each
//! `/dev/iio:deviceN`. Scans are written with the kernel's alignment rules,
//! computed here independently of the code under test.

use std::path::{Path, PathBuf};

/// One scan element of a fake device.
#[derive(Debug, Clone)]
pub struct Chan {
    /// Sysfs stem (`in_accel_x`).
    pub stem: String,
    /// Scan index.
    pub index: u32,
    /// `in_*_type` content.
    pub ty: String,
    /// Own `in_*_scale`, if any.
    pub scale: Option<String>,
    /// Own `in_*_offset`, if any.
    pub offset: Option<String>,
}

/// A channel without own scale or offset.
pub fn chan(stem: &str, index: u32, ty: &str) -> Chan {
    Chan {
        stem: stem.to_owned(),
        index,
        ty: ty.to_owned(),
        scale: None,
        offset: None,
    }
}

/// A fake device.
#[derive(Debug, Clone)]
pub struct Device {
    /// `iio:deviceN`.
    pub dir_name: String,
    /// The `name` attribute.
    pub name: String,
    /// Its channels.
    pub channels: Vec<Chan>,
    /// Shared attributes (`in_accel_scale` → `0.0023942`), written in the device directory.
    pub attrs: Vec<(String, String)>,
    /// `sampling_frequency`, if the device has one.
    pub sampling_frequency: Option<String>,
}

impl Device {
    /// A device with no channels yet.
    pub fn new(n: u32, name: &str) -> Self {
        Self {
            dir_name: format!("iio:device{n}"),
            name: name.to_owned(),
            channels: Vec::new(),
            attrs: Vec::new(),
            sampling_frequency: Some("100.000000".to_owned()),
        }
    }

    /// Adds a channel.
    pub fn with(mut self, c: Chan) -> Self {
        self.channels.push(c);
        self
    }

    /// Adds a device attribute.
    pub fn attr(mut self, name: &str, value: &str) -> Self {
        self.attrs.push((name.to_owned(), value.to_owned()));
        self
    }
}

/// The tree: `<dir>/sys` (the sysfs root) and `<dir>/dev`.
pub struct FakeIio {
    /// Sysfs root.
    pub sys: PathBuf,
    /// Directory of the character devices.
    pub dev: PathBuf,
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

impl FakeIio {
    /// An empty tree under `dir`.
    pub fn new(dir: &Path) -> Self {
        let sys = dir.join("sys");
        let dev = dir.join("dev");
        std::fs::create_dir_all(&sys).unwrap();
        std::fs::create_dir_all(&dev).unwrap();
        Self { sys, dev }
    }

    /// The directory of a device.
    pub fn dir(&self, dir_name: &str) -> PathBuf {
        self.sys.join(dir_name)
    }

    /// Creates the device's sysfs directory (its character device is made separately).
    pub fn add(&self, d: &Device) -> PathBuf {
        let dir = self.dir(&d.dir_name);
        write(&dir.join("name"), &format!("{}\n", d.name));
        if let Some(f) = &d.sampling_frequency {
            write(&dir.join("sampling_frequency"), &format!("{f}\n"));
        }
        write(&dir.join("current_timestamp_clock"), "realtime\n");
        write(&dir.join("buffer/enable"), "0\n");
        write(&dir.join("buffer/length"), "2\n");
        for c in &d.channels {
            let se = dir.join("scan_elements");
            write(&se.join(format!("{}_en", c.stem)), "0\n");
            write(
                &se.join(format!("{}_index", c.stem)),
                &format!("{}\n", c.index),
            );
            write(&se.join(format!("{}_type", c.stem)), &format!("{}\n", c.ty));
            if let Some(s) = &c.scale {
                write(&dir.join(format!("{}_scale", c.stem)), &format!("{s}\n"));
            }
            if let Some(o) = &c.offset {
                write(&dir.join(format!("{}_offset", c.stem)), &format!("{o}\n"));
            }
        }
        for (k, v) in &d.attrs {
            write(&dir.join(k), &format!("{v}\n"));
        }
        dir
    }

    /// A regular file with `bytes` as the character device.
    pub fn buffer_file(&self, dir_name: &str, bytes: &[u8]) -> PathBuf {
        let path = self.dev.join(dir_name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    /// A FIFO as the character device.
    pub fn buffer_fifo(&self, dir_name: &str) -> PathBuf {
        let path = self.dev.join(dir_name);
        let _ = std::fs::remove_file(&path);
        nix::unistd::mkfifo(&path, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
        path
    }

    /// An attribute's content, trimmed.
    pub fn read(&self, dir_name: &str, rel: &str) -> String {
        std::fs::read_to_string(self.dir(dir_name).join(rel))
            .unwrap()
            .trim()
            .to_owned()
    }

    /// `[live.iio]` pointing at this tree (devices to be appended).
    pub fn config(&self) -> String {
        format!(
            "[live.iio]\nsysfs_root = {:?}\ndev_dir = {:?}\nbuffer_length = 64\nread_scans = 16\n",
            self.sys.display().to_string(),
            self.dev.display().to_string()
        )
    }
}

/// Writes scans the way the kernel lays them out: each element aligned to
/// its storage size, the scan padded to the largest element.
#[derive(Default)]
pub struct ScanWriter {
    bytes: Vec<u8>,
    scan_start: usize,
    largest: usize,
}

/// Storage bytes, endianness and shift of a type string like `le:s12/16>>4`.
fn parse_type(ty: &str) -> (usize, bool, u32) {
    let (endian, rest) = ty.split_once(':').unwrap();
    let (sizes, shift) = rest[1..].split_once(">>").unwrap();
    let storage: usize = sizes.split_once('/').unwrap().1.parse().unwrap();
    (storage / 8, endian == "be", shift.parse().unwrap())
}

impl ScanWriter {
    /// Appends one element holding `raw` (already within its bits).
    pub fn put(&mut self, ty: &str, raw: i64) -> &mut Self {
        let (n, big, shift) = parse_type(ty);
        let offset = self.bytes.len() - self.scan_start;
        let pad = (n - offset % n) % n;
        self.bytes.extend(std::iter::repeat_n(0u8, pad));
        let bits = (n * 8) as u32;
        let mask = if bits == 64 {
            u64::MAX
        } else {
            (1u64 << bits) - 1
        };
        let word = ((raw as u64) << shift) & mask;
        let le = word.to_le_bytes();
        if big {
            self.bytes.extend(le[..n].iter().rev());
        } else {
            self.bytes.extend(&le[..n]);
        }
        self.largest = self.largest.max(n);
        self
    }

    /// Ends the scan (padding to the largest element).
    pub fn end(&mut self) -> &mut Self {
        let len = self.bytes.len() - self.scan_start;
        let pad = (self.largest - len % self.largest) % self.largest;
        self.bytes.extend(std::iter::repeat_n(0u8, pad));
        self.scan_start = self.bytes.len();
        self.largest = 0;
        self
    }

    /// Everything written.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
}

pub const S16: &str = "le:s16/16>>0";
pub const TS: &str = "le:s64/64>>0";
pub const ACC_SCALE: f64 = 0.002394; // ±8 g over 16 bits, m/s² per LSB
pub const GYRO_SCALE: f64 = 0.000266; // ±500 °/s, rad/s per LSB
pub const MAG_SCALE: f64 = 0.0001; // gauss per LSB (0.01 µT)
pub const BOOT_NS: i64 = 5_000_000_000;

/// Accelerometer then gyroscope x, y, z, 16-bit, at scan indices 0 to 5.
pub fn with_accel_gyro(device: Device) -> Device {
    device
        .with(chan("in_accel_x", 0, S16))
        .with(chan("in_accel_y", 1, S16))
        .with(chan("in_accel_z", 2, S16))
        .with(chan("in_anglvel_x", 3, S16))
        .with(chan("in_anglvel_y", 4, S16))
        .with(chan("in_anglvel_z", 5, S16))
}

/// An IMU with accel, gyro, magnetometer, an unused voltage channel and a timestamp.
pub fn imu_device() -> Device {
    with_accel_gyro(Device::new(0, "fake-imu"))
        .with(chan("in_magn_x", 6, S16))
        .with(chan("in_magn_y", 7, S16))
        .with(chan("in_magn_z", 8, S16))
        .with(chan("in_voltage0", 9, "le:u16/16>>0"))
        .with(chan("in_timestamp", 10, TS))
        .attr("in_accel_scale", &ACC_SCALE.to_string())
        .attr("in_anglvel_scale", &GYRO_SCALE.to_string())
        .attr("in_magn_scale", &MAG_SCALE.to_string())
}

pub const IMU_ENTRY: &str = "[[live.iio.devices]]\nname = \"fake-imu\"\nsampling_frequency_hz = 100.0\naccel_axes = [\"x\", \"-y\", \"-z\"]\nanglvel_axes = [\"x\", \"-y\", \"-z\"]\nmagn_axes = [\"y\", \"x\", \"-z\"]\n";

/// One scan of [`imu_device`] at rest, level, at period `k` (100 Hz) after boot.
pub fn still_imu_scan(k: i64) -> ScanWriter {
    let mut w = ScanWriter::default();
    imu_scan(
        &mut w,
        [0, 0, 4098],
        [0; 3],
        [2000, 0, 4000],
        BOOT_NS + k * 10_000_000,
    );
    w
}

/// One IMU scan (the voltage channel is disabled, so not in the scan).
pub fn imu_scan(w: &mut ScanWriter, acc: [i64; 3], gyro: [i64; 3], mag: [i64; 3], t_ns: i64) {
    for v in acc.iter().chain(&gyro).chain(&mag) {
        w.put(S16, *v);
    }
    w.put(TS, t_ns).end();
}
