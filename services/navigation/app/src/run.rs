//! The navigation process: the stage wired to iceoryx2, writing the track.

use crate::drive::{NavigationDriver, NavigationInputs, Output};
use crate::stage::NavigationStage;
use pns_config::PnsConfig;
use pns_ipc::driver::drive;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{DeadlinePlan, Domain, Handshake, IoxLink, IpcError, Service, WaitSetBuilder};
use pns_msgs::{Baro, Gnss, Heading, Health, Heartbeat, Nav, Session, Step, process};
use std::path::PathBuf;
use std::time::Duration;

/// What the navigation process is asked to do.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunOptions {
    /// Write `track.csv` and `track.geojson` here.
    pub out_dir: Option<PathBuf>,
    /// Started by a supervisor: wait for inputs as long as it takes (the
    /// supervisor judges), and after the end of stream for its shutdown.
    pub supervised: bool,
    /// The run follows a clock: the heading input has a deadline of
    /// `supervisor.deadline_periods` sensor periods.
    pub paced: bool,
    /// A restart: carry on from the predecessor's last solution, and
    /// continue its track.
    pub resume: Option<pns_navigation_core::NavResume>,
    /// A restart: the predecessor took heading samples up to this sequence number.
    pub after_input_seq: Option<u64>,
    /// Also write `heading.csv` and `gnss.csv` into `out_dir` (plots).
    pub extras: bool,
}

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The navigation settings are invalid.
    #[error(transparent)]
    Settings(#[from] pns_navigation_core::SettingsError),
    /// The track cannot be written.
    #[error("track: {0}")]
    Track(#[from] std::io::Error),
    /// The inputs did not appear.
    #[error("navigation: no publisher on heading/steps/gnss/baro/session within {0:?}")]
    StartTimeout(Duration),
}

/// Runs navigation until its input ends or a termination request arrives.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<(), RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let node = domain.node::<S>(&format!("{}navigation", domain.prefix()))?;
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let session_service = domain.open::<S, Session>(&node)?;
    let heading_service = domain.open::<S, Heading>(&node)?;
    let steps_service = domain.open::<S, Step>(&node)?;
    let gnss_service = domain.open::<S, Gnss>(&node)?;
    let baro_service = domain.open::<S, Baro>(&node)?;
    let nav_service = domain.open::<S, Nav>(&node)?;
    let heartbeat_service = domain.open::<S, Heartbeat>(&node)?;
    let health_service = domain.open::<S, Health>(&node)?;

    let session_sub = session_service.subscriber()?;
    let heading_sub = heading_service.subscriber()?;
    let steps_sub = steps_service.subscriber()?;
    let gnss_sub = gnss_service.subscriber()?;
    let baro_sub = baro_service.subscriber()?;
    let health_sub = health_service.subscriber()?;
    let mut stats = ProcessStats::new(process::NAVIGATION, std::process::id());
    let mut stage = NavigationStage::new(config.navigation)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }
    let live = domain.delivery() == pns_ipc::Delivery::Live;
    stage.set_live_delivery(live);
    if let Some(seq) = options.after_input_seq {
        heading_sub.expect_seq(seq.saturating_add(1));
    }
    let output = Output::new(
        nav_service.publisher()?,
        options.out_dir.clone(),
        options.resume.is_some(),
        options.extras,
    )?;
    let inputs = NavigationInputs {
        session: &session_sub,
        heading: &heading_sub,
        steps: &steps_sub,
        gnss: &gnss_sub,
        baro: &baro_sub,
    };
    let mut driver = NavigationDriver::new(stage, inputs, output);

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
        services: vec![
            &session_service,
            &heading_service,
            &steps_service,
            &gnss_service,
            &baro_service,
        ],
        subscribers: vec![&session_sub, &heading_sub, &steps_sub, &gnss_sub, &baro_sub],
        timeout,
    };
    // Heading wakes navigation through the steps event: after a step's
    // heading sample, and every few samples (`pns_ipc::steps_wake_every`),
    // so the deadline allows for the samples between two wake-ups.
    let cadence = f64::from(pns_ipc::steps_wake_every(domain.delivery()));
    // No health for this long: nobody is watching (live delivery only).
    let silence = Duration::from_millis(config.supervisor.tick_ms.saturating_mul(25).max(500));
    let mut link = IoxLink::new(
        &node,
        &waitset,
        Heartbeats::new(&heartbeat_service, period)?,
        &health_sub,
        Some(steps_sub.listener()),
        handshake,
    )?
    .with_deadline(options.paced.then_some(DeadlinePlan {
        periods: config.supervisor.deadline_periods,
        extra: cadence - 1.0,
    }))
    .with_linger(
        options
            .supervised
            .then(|| (process::SUPERVISOR, config.supervisor.linger_limit())),
    )
    .with_silence(live.then_some(silence));
    drive(&mut driver, &mut link, &mut stats)?;
    Ok(())
}
