//! The heading-fusion process: the stage wired to iceoryx2.

use crate::stage::HeadingStage;
use pns_config::PnsConfig;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{
    DeadlineMisses, Domain, IpcError, Publisher, Service, WaitSetBuilder, idle, wait,
    wait_for_publishers,
};
use pns_msgs::{
    FLAG_END_OF_STREAM, Gnss, Header, Heading, Health, Heartbeat, Imu, Message, Session, Step,
    process, run_state,
};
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

fn publish<S: Service, M: Message>(p: &mut Publisher<S, M>, stats: &mut ProcessStats, m: M) {
    match p.publish(m) {
        Ok(sent) => stats.published(sent.header()),
        Err(_) => stats.samples_dropped += 1,
    }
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

fn publish_quiet<S: Service, M: Message>(p: &mut Publisher<S, M>, stats: &mut ProcessStats, m: M) {
    match p.publish_quiet(m) {
        Ok(sent) => stats.published(sent.header()),
        Err(_) => stats.samples_dropped += 1,
    }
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
    let mut heading_pub = heading_service.publisher()?;
    let mut steps_pub = steps_service.publisher()?;
    let mut heartbeats = Heartbeats::new(&heartbeat_service, period)?;
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    let mut stage = HeadingStage::new(config.heading)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }

    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let mut imu_guard = Some(
        waitset
            .attach_notification(imu_sub.listener())
            .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
    );
    let mut deadline_guard = None;
    let mut misses = DeadlineMisses::default();

    heartbeats.beat(&mut stats, run_state::STARTING);
    // Supervised, the supervisor decides how long is too long.
    let timeout = if options.supervised {
        Duration::MAX
    } else {
        Duration::from_secs_f64(config.supervisor.start_timeout_s)
    };
    let mut stopped = false;
    let connected = wait_for_publishers(
        &[&imu_service, &gnss_service, &session_service],
        timeout,
        || {
            heartbeats.beat_if_due(&mut stats, run_state::STARTING);
            stopped = !idle(&waitset, Duration::from_millis(10));
            !stopped
        },
    );
    if stopped {
        return Ok(());
    }
    if !connected {
        return Err(RunError::StartTimeout(timeout));
    }
    for result in [session_sub.connect(), imu_sub.connect(), gnss_sub.connect()] {
        result?;
    }
    if let Some(seq) = options.after_input_seq {
        imu_sub.expect_seq(seq.saturating_add(1));
    }
    heartbeats.beat(&mut stats, run_state::RUNNING);

    // Navigation sleeps on the steps event (see `steps_wake_every`).
    let wake_every = pns_ipc::steps_wake_every(domain.delivery());
    let mut quiet = 0u32;
    let mut finished = false;
    while !finished {
        // No fixed tick: asleep at most until the next heartbeat is due,
        // so a stage fed every period wakes once per sample.
        let wake = wait(&waitset, heartbeats.until_due(), deadline_guard.as_ref());
        if wake.stop {
            heartbeats.beat(&mut stats, run_state::STOPPING);
            return Ok(());
        }
        imu_sub.drain_events();
        let received_before = stats.samples_in;
        while let Some(imu) = imu_sub.receive() {
            if let Some(session) = session_sub.newest() {
                stage.on_session(&session);
                // The sensor period is known now: watch the imu input.
                if options.paced && deadline_guard.is_none() && session.imu_rate_hz > 0.0 {
                    let deadline = Duration::from_secs_f64(
                        config.supervisor.deadline_periods / session.imu_rate_hz,
                    );
                    imu_guard = None;
                    deadline_guard = Some(
                        waitset
                            .attach_deadline(imu_sub.listener(), deadline)
                            .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
                    );
                }
            }
            // Fixes of a row are published before its imu sample: once the
            // imu sample is here, so are they.
            while let Some(gnss) = gnss_sub.receive() {
                if !gnss.header.is_end_of_stream() {
                    stage.on_gnss(&gnss);
                }
            }
            stats.last_input_seq = imu.header.seq;
            if imu.header.is_end_of_stream() {
                let header = Header {
                    flags: FLAG_END_OF_STREAM,
                    ..imu.header
                };
                publish_quiet(
                    &mut steps_pub,
                    &mut stats,
                    Step {
                        header,
                        ..Step::default()
                    },
                );
                publish(
                    &mut heading_pub,
                    &mut stats,
                    Heading {
                        header,
                        ..Heading::default()
                    },
                );
                steps_pub.notify();
                finished = true;
                break;
            }
            stats.samples_in += 1;
            stats.last_sensor_time_ns = imu.header.sensor_time_ns;
            let out = stage.on_imu(&imu);
            // A step goes out before the heading of the same sample, so
            // that a reader holding that heading also holds the step.
            let stepped = out.step.is_some();
            if let Some(step) = out.step {
                publish_quiet(&mut steps_pub, &mut stats, step);
            }
            publish_quiet(&mut heading_pub, &mut stats, out.heading);
            quiet += 1;
            if stepped || quiet >= wake_every {
                // Readers of `heading` alone (tools) are woken at the same
                // cadence: a wake-up per sample is a system call here and a
                // context switch there, for samples they read in batches.
                heading_pub.notify();
                steps_pub.notify();
                quiet = 0;
            }
            heartbeats.beat_if_due(&mut stats, run_state::RUNNING);
        }
        stats.samples_dropped =
            imu_sub.lost() + heading_pub.undelivered() + steps_pub.undelivered();
        misses.update(wake, stats.samples_in > received_before);
        stats.deadline_misses = misses.count;
        stats.resume = stage.resume_wire();
        heartbeats.beat_if_due(&mut stats, run_state::RUNNING);
    }
    drop(imu_guard);
    heartbeats.beat(&mut stats, run_state::FINISHED);
    tracing::info!(samples = stats.samples_in, "heading: end of stream");
    if options.supervised {
        pns_ipc::linger(
            &health_sub,
            process::NAVIGATION,
            &waitset,
            &mut heartbeats,
            &mut stats,
            config.supervisor.linger_limit(),
        );
    }
    Ok(())
}
