//! The heading-fusion process: the stage wired to iceoryx2.

use crate::stage::HeadingStage;
use pns_config::PnsConfig;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{Domain, IpcError, Publisher, Service, WaitSetBuilder, idle, wait_for_publishers};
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

fn publish_quiet<S: Service, M: Message>(p: &mut Publisher<S, M>, stats: &mut ProcessStats, m: M) {
    match p.publish_quiet(m) {
        Ok(sent) => stats.published(sent.header()),
        Err(_) => stats.samples_dropped += 1,
    }
}

/// Navigation sleeps on the `steps` event: heading notifies it after the
/// heading sample that completes a step (both are then readable), and
/// otherwise every this many samples so that navigation drains its
/// `heading` buffer long before it fills. Navigation needs a heading
/// sample promptly only when it releases a step; waking it for every
/// sample cost a context switch and a handful of system calls each.
fn nav_wake_every(delivery: pns_ipc::Delivery) -> u32 {
    let buffer =
        pns_ipc::service_settings(pns_msgs::Topic::Heading, delivery).subscriber_max_buffer;
    u32::try_from(buffer / 32).unwrap_or(8).max(1)
}

/// Runs heading fusion until its input ends or a termination request arrives.
/// `supervised`: after the end of stream, wait for navigation to finish.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    supervised: bool,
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

    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _imu_guard = waitset
        .attach_notification(imu_sub.listener())
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _tick = waitset
        .attach_interval(period)
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;

    heartbeats.beat(&mut stats, run_state::STARTING);
    let timeout = Duration::from_secs_f64(config.supervisor.start_timeout_s);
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
    heartbeats.beat(&mut stats, run_state::RUNNING);

    let wake_every = nav_wake_every(domain.delivery());
    let mut quiet = 0u32;
    let mut finished = false;
    while !finished {
        if !idle(&waitset, period) {
            heartbeats.beat(&mut stats, run_state::STOPPING);
            return Ok(());
        }
        imu_sub.drain_events();
        while let Some(imu) = imu_sub.receive() {
            if let Some(session) = session_sub.newest() {
                stage.on_session(&session);
            }
            // Fixes of a row are published before its imu sample: once the
            // imu sample is here, so are they.
            while let Some(gnss) = gnss_sub.receive() {
                if !gnss.header.is_end_of_stream() {
                    stage.on_gnss(&gnss);
                }
            }
            stats.samples_in += 1;
            stats.last_sensor_time_ns = imu.header.sensor_time_ns;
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
            let out = stage.on_imu(&imu);
            // A step goes out before the heading of the same sample, so
            // that a reader holding that heading also holds the step.
            let stepped = out.step.is_some();
            if let Some(step) = out.step {
                publish_quiet(&mut steps_pub, &mut stats, step);
            }
            publish(&mut heading_pub, &mut stats, out.heading);
            quiet += 1;
            if stepped || quiet >= wake_every {
                steps_pub.notify();
                quiet = 0;
            }
            heartbeats.beat_if_due(&mut stats, run_state::RUNNING);
        }
        stats.samples_dropped =
            imu_sub.lost() + heading_pub.undelivered() + steps_pub.undelivered();
        heartbeats.beat_if_due(&mut stats, run_state::RUNNING);
    }
    heartbeats.beat(&mut stats, run_state::FINISHED);
    tracing::info!(samples = stats.samples_in, "heading: end of stream");
    if supervised {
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
