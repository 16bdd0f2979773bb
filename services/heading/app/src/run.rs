//! The heading-fusion process: the stage wired to iceoryx2.

use crate::drive::{HeadingDriver, HeadingPorts, RunError};
use crate::stage::HeadingStage;
use pns_config::PnsConfig;
use pns_ipc::driver::drive;
use pns_ipc::telemetry::ProcessStats;
use pns_ipc::{DeadlinePlan, Domain, Handshake, Linger, Service, StageBase, start_timeout};
use pns_msgs::{Gnss, Heading, Imu, Session, Step, process};
use std::time::Duration;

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
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let base = StageBase::<S>::open(domain, "heading", period)?;
    let session_service = base.open_topic::<Session>(domain)?;
    let imu_service = base.open_topic::<Imu>(domain)?;
    let gnss_service = base.open_topic::<Gnss>(domain)?;
    let heading_service = base.open_topic::<Heading>(domain)?;
    let steps_service = base.open_topic::<Step>(domain)?;
    let ports = HeadingPorts {
        session: &session_service.subscriber()?,
        imu: &imu_service.subscriber()?,
        gnss: &gnss_service.subscriber()?,
        heading: heading_service.publisher()?,
        steps: steps_service.publisher()?,
    };
    if let Some(seq) = options.after_input_seq {
        ports.imu.expect_seq(seq.saturating_add(1));
    }
    let handshake = Handshake::Inputs {
        services: vec![&imu_service, &gnss_service, &session_service],
        subscribers: vec![ports.session, ports.imu, ports.gnss],
        timeout: start_timeout(options.supervised, config.supervisor.start_timeout()),
    };
    let mut link = base
        .link(Some(ports.imu.input()), handshake)?
        .with_deadline(options.paced.then_some(DeadlinePlan {
            periods: config.supervisor.deadline_periods,
            extra: 0.0,
        }))
        .with_linger(options.supervised.then(|| Linger {
            consumer: process::NAVIGATION,
            limit: config.supervisor.linger_limit(),
        }));
    let mut stage = HeadingStage::new(config.heading)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }
    // Navigation sleeps on the steps event (see `steps_wake_every`).
    let wake_every = pns_ipc::steps_wake_every(domain.delivery());
    let mut driver = HeadingDriver::new(stage, ports, wake_every);
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    drive(&mut driver, &mut link, &mut stats)?;
    Ok(())
}
