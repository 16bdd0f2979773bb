//! The heading-fusion process: the stage wired to iceoryx2.

use crate::drive::{HeadingDriver, HeadingPorts};
use crate::stage::HeadingStage;
use pns_config::PnsConfig;
use pns_ipc::driver::drive;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{DeadlinePlan, Domain, Handshake, IoxLink, IpcError, Service, WaitSetBuilder};
use pns_msgs::{Gnss, Heading, Health, Heartbeat, Imu, Session, Step, process};
use std::time::Duration;

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The heading settings are invalid.
    #[error(transparent)]
    Settings(#[from] pns_heading_core::SettingsError),
    /// The inputs did not appear.
    #[error("heading: no publisher on imu/gnss/session within {0:?}")]
    StartTimeout(Duration),
}

/// What the heading process is asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunOptions {
    /// Started by a supervisor: wait for inputs as long as it takes (the
    /// supervisor judges), and after the end of stream for navigation.
    pub supervised: bool,
    /// The run follows a clock: the imu input has a deadline of
    /// `supervisor.deadline_periods` sensor periods.
    pub paced: bool,
    /// A restart: carry on from the predecessor's state.
    pub resume: Option<pns_heading_core::ResumeState>,
    /// A restart: the predecessor took imu samples up to this sequence number.
    pub after_input_seq: Option<u64>,
}

/// Runs heading fusion until its input ends or a termination request arrives.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<(), RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let node = domain.node::<S>(&format!("{}heading", domain.prefix()))?;
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let session_service = domain.open::<S, Session>(&node)?;
    let imu_service = domain.open::<S, Imu>(&node)?;
    let gnss_service = domain.open::<S, Gnss>(&node)?;
    let heading_service = domain.open::<S, Heading>(&node)?;
    let steps_service = domain.open::<S, Step>(&node)?;
    let heartbeat_service = domain.open::<S, Heartbeat>(&node)?;
    let health_service = domain.open::<S, Health>(&node)?;

    let session_sub = session_service.subscriber()?;
    let imu_sub = imu_service.subscriber()?;
    let gnss_sub = gnss_service.subscriber()?;
    let health_sub = health_service.subscriber()?;
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    let mut stage = HeadingStage::new(config.heading)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }
    if let Some(seq) = options.after_input_seq {
        imu_sub.expect_seq(seq.saturating_add(1));
    }
    let ports = HeadingPorts {
        session: &session_sub,
        imu: &imu_sub,
        gnss: &gnss_sub,
        heading: heading_service.publisher()?,
        steps: steps_service.publisher()?,
    };
    // Navigation sleeps on the steps event (see `steps_wake_every`).
    let mut driver = HeadingDriver::new(stage, ports, pns_ipc::steps_wake_every(domain.delivery()));

    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    // Supervised, the supervisor decides how long is too long.
    let timeout = if options.supervised {
        Duration::MAX
    } else {
        Duration::from_secs_f64(config.supervisor.start_timeout_s)
    };
    let handshake = Handshake::Inputs {
        services: vec![&imu_service, &gnss_service, &session_service],
        subscribers: vec![&session_sub, &imu_sub, &gnss_sub],
        timeout,
    };
    let mut link = IoxLink::new(
        &node,
        &waitset,
        Heartbeats::new(&heartbeat_service, period)?,
        &health_sub,
        Some(imu_sub.listener()),
        handshake,
    )?
    .with_deadline(options.paced.then_some(DeadlinePlan {
        periods: config.supervisor.deadline_periods,
        extra: 0.0,
    }))
    .with_linger(
        options
            .supervised
            .then(|| (process::NAVIGATION, config.supervisor.linger_limit())),
    );
    drive(&mut driver, &mut link, &mut stats)?;
    Ok(())
}
