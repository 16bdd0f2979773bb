//! The acquisition process: the stage wired to iceoryx2, paced to the
//! chosen speed (live sensors pace themselves), started when the
//! supervisor says the pipeline is ready.

use crate::drive::{AcquisitionDriver, AcquisitionPorts, RunError, Speed};
use crate::source::SourceSpec;
use crate::stage::AcquisitionStage;
use pns_config::PnsConfig;
use pns_ipc::driver::drive;
use pns_ipc::telemetry::ProcessStats;
use pns_ipc::{Domain, Handshake, IpcError, Linger, Service, StageBase};
use pns_msgs::{Baro, Gnss, Imu, Session, process};
use std::time::Duration;

/// What the acquisition process is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The source.
    pub source: SourceSpec,
    /// Pacing.
    pub speed: Speed,
    /// Stop after this much sensor time, s.
    pub duration_s: Option<f64>,
    /// Wait for the supervisor's `PIPELINE_READY` before streaming, and
    /// after the end of stream until heading fusion finished.
    pub supervised: bool,
    /// Where to list rejected rows (`rejected-rows.txt`).
    pub out_dir: Option<std::path::PathBuf>,
    /// A restart: the predecessor published everything up to this sensor
    /// time, ns; carry on after it.
    pub resume_after_ns: Option<u64>,
}

/// Runs the acquisition process until the source ends or a termination
/// request arrives.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<(), RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    // Open the source first: a bad file fails before anything waits on it.
    let stage = AcquisitionStage::open(&options.source, config, options.duration_s)?;
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let base = StageBase::<S>::open(domain, "acquisition", period)?;
    let session_service = base.open_topic::<Session>(domain)?;
    let imu_service = base.open_topic::<Imu>(domain)?;
    let baro_service = base.open_topic::<Baro>(domain)?;
    let gnss_service = base.open_topic::<Gnss>(domain)?;
    let ports = AcquisitionPorts {
        session: session_service.publisher()?,
        imu: imu_service.publisher()?,
        baro: baro_service.publisher()?,
        gnss: gnss_service.publisher()?,
    };
    let mut stats = ProcessStats::new(process::ACQUISITION, std::process::id());
    let _tick = base
        .waitset
        .attach_interval(period)
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    // Streams only once every stage downstream has connected (the
    // supervisor judges how long that may take).
    let handshake = if options.supervised {
        Handshake::PipelineReady
    } else {
        Handshake::Now
    };
    let mut link = base
        .link(None, handshake)?
        .with_linger(options.supervised.then(|| Linger {
            consumer: process::HEADING,
            limit: config.supervisor.linger_limit(),
        }));
    let mut driver = AcquisitionDriver::new(stage, ports, options.speed, options.out_dir.clone())
        .resuming_after(options.resume_after_ns);
    drive(&mut driver, &mut link, &mut stats)?;
    Ok(())
}
