//! The navigation process: the stage wired to iceoryx2, writing the track.

use crate::drive::{NavigationDriver, NavigationInputs, Output, RunError};
use crate::stage::NavigationStage;
use pns_config::PnsConfig;
use pns_ipc::driver::drive;
use pns_ipc::telemetry::ProcessStats;
use pns_ipc::{
    DeadlinePlan, Domain, Handshake, IoxLink, Linger, Service, StageBase, start_timeout,
};
use pns_msgs::{Baro, Gnss, Heading, Nav, Session, Step, process};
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

/// Runs navigation until its input ends or a termination request arrives.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<(), RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let base = StageBase::<S>::open(domain, "navigation", period)?;
    let session_service = base.open_topic::<Session>(domain)?;
    let heading_service = base.open_topic::<Heading>(domain)?;
    let steps_service = base.open_topic::<Step>(domain)?;
    let gnss_service = base.open_topic::<Gnss>(domain)?;
    let baro_service = base.open_topic::<Baro>(domain)?;
    let nav_service = base.open_topic::<Nav>(domain)?;
    let (session, heading) = (session_service.subscriber()?, heading_service.subscriber()?);
    let (steps, gnss, baro) = (
        steps_service.subscriber()?,
        gnss_service.subscriber()?,
        baro_service.subscriber()?,
    );
    if let Some(seq) = options.after_input_seq {
        heading.expect_seq(seq.saturating_add(1));
    }
    let live = domain.delivery() == pns_ipc::Delivery::Live;
    let output = Output::new(
        nav_service.publisher()?,
        options.out_dir.clone(),
        options.resume.is_some(),
        options.extras,
    )?;
    let handshake = Handshake::Inputs {
        services: vec![
            &session_service,
            &heading_service,
            &steps_service,
            &gnss_service,
            &baro_service,
        ],
        subscribers: vec![&session, &heading, &steps, &gnss, &baro],
        timeout: start_timeout(options.supervised, config.supervisor.start_timeout()),
    };
    let mut link = link(
        &base,
        steps.input(),
        handshake,
        config,
        options,
        domain.delivery(),
    )?;
    let inputs = NavigationInputs {
        session: Box::new(&session),
        heading: Box::new(&heading),
        steps: Box::new(&steps),
        gnss: Box::new(&gnss),
        baro: Box::new(&baro),
    };
    let mut driver = NavigationDriver::new(stage(config, options, live)?, inputs, output);
    let mut stats = ProcessStats::new(process::NAVIGATION, std::process::id());
    drive(&mut driver, &mut link, &mut stats)?;
    Ok(())
}

fn stage(
    config: &PnsConfig,
    options: &RunOptions,
    live: bool,
) -> Result<NavigationStage, RunError> {
    let mut stage = NavigationStage::new(config.navigation)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }
    stage.set_live_delivery(live);
    Ok(stage)
}

/// Navigation sleeps on the steps event: heading notifies it after a
/// step's heading sample and every few samples
/// (`pns_ipc::steps_wake_every`), so the deadline allows for the samples
/// between two wake-ups.
fn link<'a, S: Service>(
    base: &'a StageBase<S>,
    input: pns_ipc::Input<'a, S>,
    handshake: Handshake<'a>,
    config: &PnsConfig,
    options: &RunOptions,
    delivery: pns_ipc::Delivery,
) -> Result<IoxLink<'a, S>, RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let live = delivery == pns_ipc::Delivery::Live;
    let cadence = f64::from(pns_ipc::steps_wake_every(delivery));
    // No health for this long: nobody is watching (live delivery only).
    let silence = Duration::from_millis(config.supervisor.tick_ms.saturating_mul(25).max(500));
    let link = base
        .link(Some(input), handshake)?
        .with_deadline(options.paced.then_some(DeadlinePlan {
            periods: config.supervisor.deadline_periods,
            extra: cadence - 1.0,
        }))
        .with_linger(options.supervised.then(|| Linger {
            consumer: process::SUPERVISOR,
            limit: config.supervisor.linger_limit(),
        }))
        .with_silence(live.then_some(silence));
    Ok(link)
}
