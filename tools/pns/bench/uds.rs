//! The Unix-domain-socket transport: the three stages as separate
//! processes (`pns bench-worker uds STAGE`), each reading one datagram
//! socket of its own. A datagram is a one-byte topic tag, padding, then
//! the sample's fixed layout as bytes (the same `repr(C)` layout iceoryx2
//! shares); a full receiver blocks the sender, so nothing is lost.

use super::report::StageReport;
use super::stages::{self, StageError, Wire, WireIn, WireOut};
use crate::args::ServiceName;
use clap::Args;
use pns_msgs::{Baro, Gnss, Heading, Imu, Session, Step};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Bytes before the payload: the tag, then padding to keep payloads aligned.
const HEAD: usize = 8;
/// Largest datagram.
const MAX_DATAGRAM: usize = 512;
const _: () = assert!(HEAD + size_of::<Heading>() <= MAX_DATAGRAM);

const TAG_SESSION: u8 = 1;
const TAG_IMU: u8 = 2;
const TAG_BARO: u8 = 3;
const TAG_GNSS: u8 = 4;
const TAG_HEADING: u8 = 5;
const TAG_STEP: u8 = 6;

/// `pns bench-worker uds`.
#[derive(Debug, Clone, Args)]
pub struct UdsArgs {
    /// Which stage.
    #[arg(value_enum)]
    pub stage: ServiceName,
    /// Directory of the sockets (`heading.sock`, `navigation.sock`).
    #[arg(long, value_name = "DIR")]
    pub dir: PathBuf,
    /// Configuration file.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Acquisition: sensor source.
    #[arg(long, default_value = "sim:stadium")]
    pub source: String,
    /// Acquisition: simulator seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Acquisition: pacing.
    #[arg(long, default_value = "realtime")]
    pub speed: String,
    /// Acquisition: stop after this much sensor time, s.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the stage's report (JSON) here.
    #[arg(long, value_name = "FILE")]
    pub report: PathBuf,
}

/// Encodes `message` into `buf`; returns the datagram's length.
pub fn encode(message: &Wire, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let (tag, bytes): (u8, &[u8]) = match message {
        Wire::Session(m) => (TAG_SESSION, bytemuck::bytes_of(m)),
        Wire::Imu(m) => (TAG_IMU, bytemuck::bytes_of(m)),
        Wire::Baro(m) => (TAG_BARO, bytemuck::bytes_of(m)),
        Wire::Gnss(m) => (TAG_GNSS, bytemuck::bytes_of(m)),
        Wire::Heading(m) => (TAG_HEADING, bytemuck::bytes_of(m)),
        Wire::Step(m) => (TAG_STEP, bytemuck::bytes_of(m)),
    };
    if let Some(t) = buf.first_mut() {
        *t = tag;
    }
    let end = HEAD + bytes.len();
    if let Some(dst) = buf.get_mut(HEAD..end) {
        dst.copy_from_slice(bytes);
    }
    end
}

/// Decodes a datagram; None for an unknown tag or a wrong length.
pub fn decode(datagram: &[u8]) -> Option<Wire> {
    let payload = datagram.get(HEAD..)?;
    fn read<T: bytemuck::Pod>(payload: &[u8]) -> Option<T> {
        bytemuck::try_pod_read_unaligned(payload).ok()
    }
    Some(match *datagram.first()? {
        TAG_SESSION => Wire::Session(read::<Session>(payload)?),
        TAG_IMU => Wire::Imu(read::<Imu>(payload)?),
        TAG_BARO => Wire::Baro(read::<Baro>(payload)?),
        TAG_GNSS => Wire::Gnss(read::<Gnss>(payload)?),
        TAG_HEADING => Wire::Heading(read::<Heading>(payload)?),
        TAG_STEP => Wire::Step(read::<Step>(payload)?),
        _ => return None,
    })
}

struct SocketOut {
    socket: UnixDatagram,
    buf: [u8; MAX_DATAGRAM],
    stage: &'static str,
}

impl WireOut for SocketOut {
    fn send(&mut self, message: &Wire) -> Result<(), StageError> {
        let n = encode(message, &mut self.buf);
        let datagram = self.buf.get(..n).unwrap_or_default();
        match self.socket.send(datagram) {
            Ok(sent) if sent == n => Ok(()),
            Ok(sent) => Err(self.err(format!("short send ({sent} of {n} bytes)"))),
            Err(e) => Err(self.err(e.to_string())),
        }
    }
}

impl SocketOut {
    fn err(&self, reason: String) -> StageError {
        StageError::Transport {
            stage: self.stage,
            reason,
        }
    }
}

struct SocketIn {
    socket: UnixDatagram,
    buf: [u8; MAX_DATAGRAM],
    stage: &'static str,
}

impl WireIn for SocketIn {
    fn recv(&mut self) -> Result<Wire, StageError> {
        let err = |reason: String| StageError::Transport {
            stage: self.stage,
            reason,
        };
        let n = self
            .socket
            .recv(&mut self.buf)
            .map_err(|e| err(e.to_string()))?;
        let datagram = self.buf.get(..n).unwrap_or_default();
        decode(datagram).ok_or_else(|| err(format!("undecodable datagram of {n} bytes")))
    }
}

/// The socket a stage reads, in `dir`.
pub fn socket_path(dir: &Path, stage: ServiceName) -> PathBuf {
    dir.join(format!("{}.sock", stage.as_str()))
}

fn bind(dir: &Path, stage: ServiceName) -> Result<SocketIn, String> {
    let path = socket_path(dir, stage);
    let _ = std::fs::remove_file(&path);
    let socket = UnixDatagram::bind(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(SocketIn {
        socket,
        buf: [0; MAX_DATAGRAM],
        stage: stage.as_str(),
    })
}

/// Connects to the stage `to`'s socket, waiting up to 10 s for it to appear.
fn connect(dir: &Path, from: ServiceName, to: ServiceName) -> Result<SocketOut, String> {
    let path = socket_path(dir, to);
    let start = Instant::now();
    let socket = UnixDatagram::unbound().map_err(|e| e.to_string())?;
    loop {
        match socket.connect(&path) {
            Ok(()) => {
                return Ok(SocketOut {
                    socket,
                    buf: [0; MAX_DATAGRAM],
                    stage: from.as_str(),
                });
            }
            Err(e) if start.elapsed() > Duration::from_secs(10) => {
                return Err(format!("{}: {e}", path.display()));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Runs one stage (the worker process's body) and writes its report.
pub fn worker(args: &UdsArgs, refused: Vec<String>) -> Result<(), String> {
    let loaded =
        pns_config::LoadedConfig::load(args.config.as_deref()).map_err(|e| e.to_string())?;
    let config = &loaded.config;
    let dir = &args.dir;
    let mut report: StageReport = match args.stage {
        ServiceName::Navigation => {
            let input = bind(dir, ServiceName::Navigation)?;
            let stage = pns_navigation::NavigationStage::new(config.navigation)
                .map_err(|e| e.to_string())?;
            stages::navigation(stage, input)
                .map_err(|e| e.to_string())?
                .0
        }
        ServiceName::Heading => {
            let input = bind(dir, ServiceName::Heading)?;
            let out = connect(dir, ServiceName::Heading, ServiceName::Navigation)?;
            let stage =
                pns_heading::HeadingStage::new(config.heading).map_err(|e| e.to_string())?;
            stages::heading(stage, input, out).map_err(|e| e.to_string())?
        }
        ServiceName::Acquisition => {
            let source = pns_acquisition::SourceSpec::parse(&args.source, args.seed)
                .map_err(|e| e.to_string())?;
            let speed = pns_acquisition::Speed::parse(&args.speed)?;
            let stage = pns_acquisition::AcquisitionStage::open(&source, config, args.duration)
                .map_err(|e| e.to_string())?;
            let to_heading = connect(dir, ServiceName::Acquisition, ServiceName::Heading)?;
            let to_nav = connect(dir, ServiceName::Acquisition, ServiceName::Navigation)?;
            stages::acquisition(stage, speed, to_heading, to_nav).map_err(|e| e.to_string())?
        }
    };
    report.refused = refused;
    let text = serde_json::to_string(&report).map_err(|e| e.to_string())?;
    std::fs::write(&args.report, text).map_err(|e| format!("{}: {e}", args.report.display()))
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::field_reassign_with_default)]
mod tests {
    use super::*;

    #[test]
    fn every_message_round_trips_through_a_datagram() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let mut imu = Imu::default();
        imu.header.seq = 7;
        imu.gyro_radps = [0.1, -0.2, 0.3];
        let step = Step {
            index: 3,
            azimuth_rad: 1.5,
            ..Step::default()
        };
        for m in [
            Wire::Imu(imu),
            Wire::Step(step),
            Wire::Session(Session::default()),
            Wire::Heading(Heading::default()),
            Wire::Baro(Baro::default()),
            Wire::Gnss(Gnss::default()),
        ] {
            let n = encode(&m, &mut buf);
            assert_eq!(decode(&buf[..n]), Some(m));
        }
        assert_eq!(decode(&[9, 0, 0, 0, 0, 0, 0, 0]), None);
        let n = encode(&Wire::Imu(imu), &mut buf);
        assert_eq!(decode(&buf[..n - 1]), None, "a short datagram is refused");
    }
}
