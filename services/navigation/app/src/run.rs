//! The navigation process: the stage wired to iceoryx2, writing the track.

use crate::stage::NavigationStage;
use pns_config::PnsConfig;
use pns_formats::TrackWriter;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{
    DeadlineMisses, Domain, IpcError, Publisher, Service, WaitSetBuilder, idle, wait,
    wait_for_publishers,
};
use pns_msgs::{
    Baro, FLAG_END_OF_STREAM, Gnss, Header, Heading, Health, Heartbeat, Nav, Session, Step,
    process, run_state,
};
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

/// The nav publisher and the track files, fed by the stage.
struct Output<S: Service> {
    publisher: Publisher<S, Nav>,
    dir: Option<PathBuf>,
    track: Option<TrackWriter>,
    /// Continue the track of a predecessor instead of starting one.
    resume_track: bool,
    extras: Option<crate::ExtrasWriter>,
    error: Option<std::io::Error>,
}

impl<S: Service> Output<S> {
    fn open_track(&mut self, geodetic: bool) {
        if self.track.is_some() {
            return;
        }
        if let Some(dir) = &self.dir {
            let opened = if self.resume_track {
                TrackWriter::resume(dir, geodetic)
            } else {
                TrackWriter::create(dir, geodetic)
            };
            match opened {
                Ok(w) => self.track = Some(w),
                Err(e) => self.error = Some(e),
            }
        }
    }

    fn emit(&mut self, nav: Nav, stats: &mut ProcessStats) {
        self.open_track(false);
        if let Some(track) = self.track.as_mut()
            && let Err(e) = track.write(&nav)
        {
            self.error.get_or_insert(e);
        }
        if let Some(x) = self.extras.as_mut() {
            x.on_nav(&nav);
        }
        match self.publisher.publish(nav) {
            Ok(sent) => stats.published(&sent.header),
            Err(_) => stats.samples_dropped += 1,
        }
    }

    fn finish(&mut self) -> Result<(), std::io::Error> {
        self.open_track(false);
        if let Some(track) = self.track.take() {
            track.finish()?;
        }
        if let Some(x) = self.extras.take() {
            x.finish()?;
        }
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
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
    let mut heartbeats = Heartbeats::new(&heartbeat_service, period)?;
    let mut stats = ProcessStats::new(process::NAVIGATION, std::process::id());
    let mut stage = NavigationStage::new(config.navigation)?;
    if let Some(resume) = &options.resume {
        stage.resume(resume);
    }
    let live = domain.delivery() == pns_ipc::Delivery::Live;
    stage.set_live_delivery(live);
    // No health for this long: nobody is watching (live delivery only).
    let silence = Duration::from_millis(config.supervisor.tick_ms.saturating_mul(25).max(500));
    let mut last_health = std::time::Instant::now();
    let mut output = Output {
        publisher: nav_service.publisher()?,
        dir: options.out_dir.clone(),
        track: None,
        resume_track: options.resume.is_some(),
        extras: match (&options.out_dir, options.extras) {
            (Some(dir), true) => Some(crate::ExtrasWriter::create(dir)?),
            _ => None,
        },
        error: None,
    };

    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    // Heading wakes navigation through the steps event: after a step's
    // heading sample, and every few samples (`pns_ipc::steps_wake_every`).
    let mut steps_guard = Some(
        waitset
            .attach_notification(steps_sub.listener())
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
    let inputs: [&dyn pns_ipc::HasPublishers; 5] = [
        &session_service,
        &heading_service,
        &steps_service,
        &gnss_service,
        &baro_service,
    ];
    let connected = wait_for_publishers(&inputs, timeout, || {
        heartbeats.beat_if_due(&mut stats, run_state::STARTING);
        stopped = !idle(&waitset, Duration::from_millis(10));
        !stopped
    });
    if stopped {
        return Ok(());
    }
    if !connected {
        return Err(RunError::StartTimeout(timeout));
    }
    for result in [
        session_sub.connect(),
        heading_sub.connect(),
        steps_sub.connect(),
        gnss_sub.connect(),
        baro_sub.connect(),
    ] {
        result?;
    }
    if let Some(seq) = options.after_input_seq {
        heading_sub.expect_seq(seq.saturating_add(1));
    }
    heartbeats.beat(&mut stats, run_state::RUNNING);

    let mut watermark = 0u64;
    let mut end_of_stream = false;
    while !end_of_stream {
        // No fixed tick: asleep at most until the next heartbeat is due.
        let wake = wait(
            &waitset,
            heartbeats.until_due(),
            deadline_guard.as_ref().or(steps_guard.as_ref()),
        );
        if wake.stop {
            output.finish()?;
            heartbeats.beat(&mut stats, run_state::STOPPING);
            return Ok(());
        }
        // Heading notifies both events together; a tick leaves nothing to
        // drain (and each drain is a system call, most often for nothing).
        if wake.input_notified {
            heading_sub.drain_events();
            steps_sub.drain_events();
        }
        let received_before = stats.samples_in;
        if let Some(session) = session_sub.newest() {
            stage.on_session(&session);
            output.open_track(has_reference(&session));
            // The sensor period is known now: watch heading's wake-ups.
            if options.paced && deadline_guard.is_none() && session.imu_rate_hz > 0.0 {
                // Heading wakes navigation every few samples, not every one.
                let cadence = f64::from(pns_ipc::steps_wake_every(domain.delivery()));
                let deadline = Duration::from_secs_f64(
                    (config.supervisor.deadline_periods + cadence - 1.0) / session.imu_rate_hz,
                );
                steps_guard = None;
                deadline_guard = Some(
                    waitset
                        .attach_deadline(steps_sub.listener(), deadline)
                        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
                );
            }
        }
        if let Some(health) = health_sub.newest() {
            stage.on_health(&health);
            last_health = std::time::Instant::now();
        } else if live && last_health.elapsed() > silence {
            stage.on_supervisor_silent();
        }
        stage.on_inputs_lost(
            heading_sub.lost() + steps_sub.lost() + gnss_sub.lost() + baro_sub.lost(),
        );
        // The watermark first: every step up to it, and every fix up to the
        // heading's time, was published before the heading sample, so
        // draining them afterwards gets them all.
        while let Some(heading) = heading_sub.receive() {
            stats.samples_in += 1;
            stats.last_input_seq = heading.header.seq;
            if heading.header.is_end_of_stream() {
                end_of_stream = true;
            } else {
                // Not the heading's own time: steps come out after their
                // heel strike, so the watermark is where they are complete.
                watermark = watermark.max(heading.steps_complete_ns);
                stats.last_sensor_time_ns = watermark;
                if let Some(x) = output.extras.as_mut() {
                    x.on_heading(&heading);
                }
            }
        }
        while let Some(step) = steps_sub.receive() {
            if !step.header.is_end_of_stream() {
                stage.on_step(&step, &mut |nav: Nav| output.emit(nav, &mut stats));
            }
        }
        while let Some(gnss) = gnss_sub.receive() {
            if !gnss.header.is_end_of_stream() {
                stage.on_gnss(&gnss);
                if let Some(x) = output.extras.as_mut() {
                    x.on_gnss(&gnss, stage.navigator().reference());
                }
            }
        }
        while let Some(baro) = baro_sub.receive() {
            if !baro.header.is_end_of_stream() {
                stage.on_baro(&baro);
            }
        }
        let mut emit = |nav: Nav| output.emit(nav, &mut stats);
        stage.advance(watermark, &mut emit);
        if end_of_stream {
            stage.finish(&mut emit);
        }
        stats.samples_dropped =
            heading_sub.lost() + steps_sub.lost() + output.publisher.undelivered();
        misses.update(wake, stats.samples_in > received_before);
        stats.deadline_misses = misses.count;
        heartbeats.beat_if_due(&mut stats, run_state::RUNNING);
    }
    drop(steps_guard);
    let header = Header {
        sensor_time_ns: watermark,
        flags: FLAG_END_OF_STREAM,
        ..Header::default()
    };
    let _ = output.publisher.publish(Nav {
        header,
        ..Nav::default()
    });
    output.finish()?;
    heartbeats.beat(&mut stats, run_state::FINISHED);
    tracing::info!(steps = stats.samples_out, "navigation: end of stream");
    if options.supervised {
        pns_ipc::linger(
            &health_sub,
            process::SUPERVISOR,
            &waitset,
            &mut heartbeats,
            &mut stats,
            config.supervisor.linger_limit(),
        );
    }
    Ok(())
}

fn has_reference(session: &Session) -> bool {
    crate::convert::reference(session).is_some()
}
