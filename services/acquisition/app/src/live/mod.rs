//! The live source (`--source live`): Linux IIO sensors and a GNSS feed
//! (gpsd or a serial NMEA receiver), as configured in `[live]`.
//!
//! The first configured device with an accelerometer clocks the IMU
//! samples; the others (a magnetometer, a barometer, a gyroscope split into
//! its own device) are drained alongside it and their newest values join
//! each sample, matched by the devices' timestamps when they have them. A
//! barometer value travels once, on the first sample after it was measured.
//!
//! Sample time is the clocking device's timestamp channel (set to the
//! monotonic clock) relative to its first scan, or, without one, the scan
//! count over the sampling frequency. Every buffer is allocated when the
//! source opens; the per-sample path reads into them and allocates nothing.
//! A truncated scan or a timestamp that does not advance becomes a sample
//! whose values are NaN (so it carries the invalid bits), counted as rejected.

mod buffer;
pub mod gnss;
pub mod sysfs;

use buffer::{Filled, ScanReader};
use pns_acquisition_core::iio::{Scan, present};
use pns_acquisition_core::{GnssFix, RawSample};
use pns_config::{GnssSource, LiveSettings};
use std::os::fd::AsFd as _;
use std::path::Path;
use std::time::Duration;
pub use sysfs::IioDevice;

/// Why the live source cannot be used; every variant names the path or setting.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// A file or device could not be read, written or opened.
    #[error("{path}: cannot {op}: {source}")]
    Io {
        /// The path.
        path: String,
        /// What was attempted.
        op: &'static str,
        /// The system's reason.
        source: std::io::Error,
    },
    /// A sysfs value does not parse.
    #[error("{path}: {value:?} is not {expected}")]
    Malformed {
        /// The attribute.
        path: String,
        /// Its content.
        value: String,
        /// What it should be.
        expected: &'static str,
    },
    /// No device of that name.
    #[error("live.iio: no IIO device {name:?} under {root} (there: {found})")]
    NoDevice {
        /// The configured name.
        name: String,
        /// The sysfs root.
        root: String,
        /// What is there.
        found: String,
    },
    /// The enabled channels make no usable scan.
    #[error("{path}: {reason}")]
    Layout {
        /// The `scan_elements` directory.
        path: String,
        /// Why.
        reason: String,
    },
    /// The configuration cannot work.
    #[error("{0}")]
    Config(String),
}

/// One live IMU sample with what the wire needs beyond a [`RawSample`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveSample {
    /// The sample.
    pub raw: RawSample,
    /// A sensor read at the limit of its range.
    pub saturated: bool,
    /// Satellites of the fix in `raw.gnss` (0 when unknown).
    pub satellites: u32,
}

/// What a pull brought.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LivePull {
    /// A sample.
    Sample(LiveSample),
    /// Nothing within the wait (or a signal arrived).
    Idle,
    /// The clocking device's stream ended (a pipe or file standing in for it).
    End,
}

struct Device {
    io: IioDevice,
    reader: ScanReader,
    label: String,
}

impl Device {
    fn fill(&mut self) -> Result<Filled, LiveError> {
        self.reader
            .fill(&mut self.io.file)
            .map_err(|source| LiveError::Io {
                path: self.io.char_path.display().to_string(),
                op: "read",
                source,
            })
    }
}

/// Newest values from the devices that do not clock the samples.
#[derive(Debug, Clone, Copy)]
struct Latest {
    scan: Scan,
    pressure_fresh: bool,
    saturated: bool,
}

/// At most this many rejected scans are described (all are counted).
const MAX_MESSAGES: usize = 20;

/// The open live source.
pub struct LiveSource {
    clock: Device,
    others: Vec<Device>,
    gnss: Option<gnss::GnssFeed>,
    latest: Latest,
    period_ns: u64,
    scans: u64,
    first_device_ns: Option<i64>,
    last_device_ns: Option<i64>,
    last_t_ns: Option<u64>,
    rejected: u64,
    messages: Vec<String>,
    started: bool,
}

impl LiveSource {
    /// Finds, configures and opens every configured device and starts the
    /// GNSS feed. Errors name the device, file or setting.
    pub fn open(settings: &LiveSettings) -> Result<Self, LiveError> {
        let iio = &settings.iio;
        if iio.devices.is_empty() {
            return Err(LiveError::Config(
                "live.iio.devices: no IIO device configured ([[live.iio.devices]] in the configuration)"
                    .to_owned(),
            ));
        }
        let root = Path::new(&iio.sysfs_root);
        let dev_dir = Path::new(&iio.dev_dir);
        let mut devices = Vec::with_capacity(iio.devices.len());
        for d in &iio.devices {
            let io = IioDevice::open(root, dev_dir, d, iio.buffer_length)?;
            let reader = ScanReader::new(
                io.decoder.layout().scan_bytes(),
                usize::try_from(iio.read_scans).unwrap_or(32),
            );
            let label = io.label();
            tracing::info!(
                device = %label,
                rate_hz = io.rate_hz,
                scan_bytes = io.decoder.layout().scan_bytes(),
                channels = ?io.decoder.layout().elements().iter().map(|e| e.spec.id.stem()).collect::<Vec<_>>(),
                "live: IIO device configured"
            );
            devices.push(Device { io, reader, label });
        }
        let Some(clock_at) = devices
            .iter()
            .position(|d| d.io.decoder.present() & present::ACCEL != 0)
        else {
            return Err(LiveError::Config(format!(
                "live.iio.devices: none of {} has an accelerometer (in_accel_*) to clock the samples",
                devices
                    .iter()
                    .map(|d| d.label.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        let clock = devices.remove(clock_at);
        let has_timestamp = clock.io.decoder.present() & present::TIMESTAMP != 0;
        let rate = clock.io.rate_hz;
        if !(has_timestamp || rate.is_finite() && rate > 0.0) {
            return Err(LiveError::Config(format!(
                "{}: neither a timestamp channel nor a sampling_frequency: no clock for the samples",
                clock.label
            )));
        }
        let period_ns = if rate.is_finite() && rate > 0.0 {
            (1e9 / rate) as u64
        } else {
            10_000_000
        };
        let gnss = match settings.gnss.source {
            GnssSource::None => None,
            GnssSource::Gpsd => Some(gnss::GnssFeed::gpsd(&settings.gnss)?),
            GnssSource::Nmea => Some(gnss::GnssFeed::nmea(&settings.gnss)?),
        };
        Ok(Self {
            clock,
            others: devices,
            gnss,
            latest: Latest {
                scan: Scan::default(),
                pressure_fresh: false,
                saturated: false,
            },
            period_ns,
            scans: 0,
            first_device_ns: None,
            last_device_ns: None,
            last_t_ns: None,
            rejected: 0,
            messages: Vec::with_capacity(MAX_MESSAGES),
            started: false,
        })
    }

    /// Nominal IMU rate, Hz (NaN when the clocking device has no sampling frequency).
    pub fn nominal_rate_hz(&self) -> f64 {
        self.clock.io.rate_hz
    }

    /// Scans rejected (truncated, time not advancing).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The first rejected scans, described.
    pub fn rejected_messages(&self) -> &[String] {
        &self.messages
    }

    /// The GNSS feed's counters, if there is a feed.
    pub fn gnss_stats(&self) -> Option<&gnss::FeedStats> {
        self.gnss.as_ref().map(gnss::GnssFeed::stats)
    }

    fn reject(&mut self, what: std::fmt::Arguments<'_>) {
        self.rejected += 1;
        if self.messages.len() < MAX_MESSAGES {
            self.messages.push(format!(
                "{}: scan {}: {what}",
                self.clock.io.char_path.display(),
                self.scans
            ));
        }
    }

    fn start(&mut self) -> Result<(), LiveError> {
        self.clock.io.start()?;
        for d in &mut self.others {
            d.io.start()?;
        }
        self.started = true;
        Ok(())
    }

    /// Waits at most `wait` for the next sample.
    pub fn pull(&mut self, wait: Duration) -> Result<LivePull, LiveError> {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        if !self.started {
            self.start()?;
        }
        let mut waited = false;
        loop {
            if let Some(bytes) = self.clock.reader.peek() {
                let decoded = self.clock.io.decoder.decode(bytes);
                self.clock.reader.consume();
                return Ok(LivePull::Sample(match decoded {
                    Ok(scan) => self.sample(&scan),
                    Err(short) => self.malformed(format_args!("{short}")),
                }));
            }
            if self.clock.reader.at_end() {
                if let Some(bytes) = self.clock.reader.take_partial() {
                    let expected = self.clock.io.decoder.layout().scan_bytes();
                    return Ok(LivePull::Sample(self.malformed(format_args!(
                        "truncated scan: {bytes} of {expected} bytes at the end of the stream"
                    ))));
                }
                return Ok(LivePull::End);
            }
            match self.clock.fill()? {
                Filled::Bytes(_) | Filled::End => continue,
                Filled::Nothing if waited => return Ok(LivePull::Idle),
                Filled::Nothing => {}
            }
            waited = true;
            let timeout = PollTimeout::try_from(wait).unwrap_or(PollTimeout::MAX);
            let mut fds = [PollFd::new(self.clock.io.file.as_fd(), PollFlags::POLLIN)];
            match poll(&mut fds, timeout) {
                Ok(0) | Err(nix::errno::Errno::EINTR) => return Ok(LivePull::Idle),
                Ok(_) => {}
                Err(e) => {
                    return Err(LiveError::Io {
                        path: self.clock.io.char_path.display().to_string(),
                        op: "wait for samples on",
                        source: std::io::Error::from(e),
                    });
                }
            }
        }
    }

    /// Applies the other devices' scans up to `device_ns` (all of them when
    /// the clock has no timestamps or they have none).
    fn catch_up(&mut self, device_ns: Option<i64>) -> Result<(), LiveError> {
        for d in &mut self.others {
            let timed = d.io.decoder.present() & present::TIMESTAMP != 0;
            let mut filled = false;
            loop {
                let Some(bytes) = d.reader.peek() else {
                    if filled || d.reader.at_end() {
                        break;
                    }
                    filled = true;
                    match d.fill()? {
                        Filled::Bytes(_) => continue,
                        Filled::Nothing | Filled::End => break,
                    }
                };
                let Ok(scan) = d.io.decoder.decode(bytes) else {
                    d.reader.consume();
                    continue;
                };
                if timed && device_ns.is_some_and(|t| scan.timestamp_ns > t) {
                    break;
                }
                d.reader.consume();
                merge(&mut self.latest, &scan);
            }
        }
        Ok(())
    }

    fn next_t(&self) -> u64 {
        self.last_t_ns.map_or(0, |t| t + self.period_ns)
    }

    fn malformed(&mut self, what: std::fmt::Arguments<'_>) -> LiveSample {
        self.reject(what);
        self.scans += 1;
        let t = self.next_t();
        self.last_t_ns = Some(t);
        let nan = [f64::NAN; 3];
        LiveSample {
            raw: RawSample {
                t_ns: t,
                acc_mps2: nan,
                gyro_radps: nan,
                mag_ut: nan,
                temperature_c: f64::NAN,
                pressure_pa: None,
                gnss: None,
            },
            saturated: false,
            satellites: 0,
        }
    }

    fn sample(&mut self, scan: &Scan) -> LiveSample {
        let timed = scan.present & present::TIMESTAMP != 0;
        let device_ns = if timed {
            scan.timestamp_ns
        } else {
            i64::try_from(self.scans.saturating_mul(self.period_ns)).unwrap_or(i64::MAX)
        };
        if let Some(last) = self.last_device_ns
            && device_ns <= last
        {
            return self.malformed(format_args!(
                "timestamp {device_ns} ns does not advance past {last} ns"
            ));
        }
        self.scans += 1;
        self.last_device_ns = Some(device_ns);
        let first = *self.first_device_ns.get_or_insert(device_ns);
        let t = u64::try_from(device_ns.saturating_sub(first)).unwrap_or(0);
        self.last_t_ns = Some(t);
        if let Err(e) = self.catch_up(timed.then_some(device_ns)) {
            // A secondary device failing must not stop the IMU: its values go stale.
            tracing::warn!("{e}");
        }
        let pick = |own: u32, mine: [f64; 3], theirs: [f64; 3]| {
            if scan.present & own != 0 {
                mine
            } else {
                theirs
            }
        };
        let l = &mut self.latest;
        let pressure = if scan.present & present::PRESSURE != 0 {
            Some(scan.pressure_pa)
        } else if l.pressure_fresh {
            Some(l.scan.pressure_pa)
        } else {
            None
        };
        l.pressure_fresh = false;
        let saturated = scan.saturated || l.saturated;
        l.saturated = false;
        let raw = RawSample {
            t_ns: t,
            acc_mps2: scan.acc_mps2,
            gyro_radps: pick(present::ANGLVEL, scan.gyro_radps, l.scan.gyro_radps),
            mag_ut: pick(present::MAGN, scan.mag_ut, l.scan.mag_ut),
            temperature_c: if scan.present & present::TEMP != 0 {
                scan.temperature_c
            } else {
                l.scan.temperature_c
            },
            pressure_pa: pressure,
            gnss: None,
        };
        let (gnss, satellites) = match self.gnss.as_ref().and_then(gnss::GnssFeed::next_fix) {
            Some((fix, n)) => (Some(fix), n),
            None => (None::<GnssFix>, 0),
        };
        LiveSample {
            raw: RawSample { gnss, ..raw },
            saturated,
            satellites,
        }
    }
}

fn merge(latest: &mut Latest, scan: &Scan) {
    let l = &mut latest.scan;
    if scan.present & present::ANGLVEL != 0 {
        l.gyro_radps = scan.gyro_radps;
    }
    if scan.present & present::MAGN != 0 {
        l.mag_ut = scan.mag_ut;
    }
    if scan.present & present::TEMP != 0 {
        l.temperature_c = scan.temperature_c;
    }
    if scan.present & present::PRESSURE != 0 {
        l.pressure_pa = scan.pressure_pa;
        latest.pressure_fresh = true;
    }
    latest.saturated |= scan.saturated;
}
