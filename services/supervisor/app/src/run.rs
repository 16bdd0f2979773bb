//! The supervisor process.

use crate::children::{ChildSpec, Running};
use crate::summary::{ProcessRecord, new_summary, process_summary};
use nix::sys::signal::Signal;
use pns_config::PnsConfig;
use pns_formats::Summary;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::{Domain, IpcError, Service, TopicService, WaitSetBuilder, idle};
use pns_msgs::{
    Baro, Gnss, Header, Heading, Health, Heartbeat, Imu, Nav, Session, Step, health_state, process,
    run_state, system_flags,
};
use pns_supervisor_core::{Beat, ProcessHealth, State};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the supervisor is asked to run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The pipeline processes.
    pub children: Vec<ChildSpec>,
    /// Where `summary.json` goes.
    pub out_dir: Option<PathBuf>,
    /// The source, as in the summary.
    pub source: String,
    /// Judge latency (paced runs); as-fast-as-possible runs queue by design.
    pub judge_latency: bool,
}

/// Why the supervisor could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A child could not be started.
    #[error("cannot start {process}: {source}")]
    Spawn {
        /// Which.
        process: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// `summary.json` cannot be written.
    #[error("summary: {0}")]
    Summary(std::io::Error),
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// What happened.
    pub summary: Summary,
    /// Every process finished its stream and exited normally.
    pub success: bool,
    /// Why not, when not.
    pub failure: Option<String>,
}

/// The services, held open for the whole run so that they outlive any
/// process restart and every process opens them with identical settings.
#[allow(dead_code)]
struct Services<S: Service> {
    session: TopicService<S, Session>,
    imu: TopicService<S, Imu>,
    baro: TopicService<S, Baro>,
    gnss: TopicService<S, Gnss>,
    heading: TopicService<S, Heading>,
    steps: TopicService<S, Step>,
    nav: TopicService<S, Nav>,
    heartbeat: TopicService<S, Heartbeat>,
    health: TopicService<S, Health>,
}

struct Watched {
    health: ProcessHealth,
    child: Option<Running>,
    heartbeat: Option<Heartbeat>,
    pids: Vec<u32>,
    counts: [(State, u64); 8],
}

impl Watched {
    fn new(now: u64) -> Self {
        Self {
            health: ProcessHealth::new(now),
            child: None,
            heartbeat: None,
            pids: Vec::new(),
            counts: State::ALL.map(|s| (s, 0)),
        }
    }

    fn count(&mut self) {
        let state = self.health.state();
        if let Some(c) = self.counts.iter_mut().find(|(s, _)| *s == state) {
            c.1 += 1;
        }
    }
}

fn wire_state(state: State) -> u32 {
    match state {
        State::Starting => health_state::STARTING,
        State::Ok => health_state::OK,
        State::Late => health_state::LATE,
        State::Stalled => health_state::STALLED,
        State::Dead => health_state::DEAD,
        State::Restarted => health_state::RESTARTED,
        State::Failed => health_state::FAILED,
        State::Finished => health_state::FINISHED,
    }
}

/// Runs the pipeline to its end (or to a termination request) and writes
/// `summary.json`.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<Outcome, RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let wall = Instant::now();
    let node = domain.node::<S>(&format!("{}supervisor", domain.prefix()))?;
    let services = Services {
        session: domain.open::<S, Session>(&node)?,
        imu: domain.open::<S, Imu>(&node)?,
        baro: domain.open::<S, Baro>(&node)?,
        gnss: domain.open::<S, Gnss>(&node)?,
        heading: domain.open::<S, Heading>(&node)?,
        steps: domain.open::<S, Step>(&node)?,
        nav: domain.open::<S, Nav>(&node)?,
        heartbeat: domain.open::<S, Heartbeat>(&node)?,
        health: domain.open::<S, Health>(&node)?,
    };
    let heartbeat_sub = services.heartbeat.subscriber()?;
    let nav_sub = services.nav.subscriber()?;
    let session_sub = services.session.subscriber()?;
    let mut health_pub = services.health.publisher()?;
    let settings = config.supervisor;
    let tick = Duration::from_millis(settings.tick_ms);
    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _hb_guard = waitset
        .attach_notification(heartbeat_sub.listener())
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _nav_guard = waitset
        .attach_notification(nav_sub.listener())
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _tick = waitset
        .attach_interval(tick)
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;

    let start_ns = monotonic_ns();
    let mut watched: Vec<Watched> = (0..process::COUNT)
        .map(|_| Watched::new(start_ns))
        .collect();
    for spec in &options.children {
        let running = Running::spawn(spec).map_err(|source| RunError::Spawn {
            process: process::name(spec.process),
            source,
        })?;
        tracing::info!(
            process = process::name(spec.process),
            pid = running.pid,
            "started"
        );
        if let Some(w) = watched.get_mut(spec.process as usize) {
            w.pids.push(running.pid);
            w.child = Some(running);
        }
    }
    if let Some(me) = watched.get_mut(process::SUPERVISOR as usize) {
        me.pids.push(std::process::id());
        me.health.on_beat(
            Beat {
                running: true,
                finished: false,
                window_latency_ns: 0,
            },
            start_ns,
        );
    }
    let children: Vec<u32> = options.children.iter().map(|c| c.process).collect();

    let heartbeat_ns = config.ipc.heartbeat_period_ms * 1_000_000;
    let stall_ns = (settings.stall_heartbeats * heartbeat_ns as f64) as u64;
    let mut sensor_period_ns = 10_000_000u64;
    let mut last_nav: Option<Nav> = None;
    let mut nav_finished = false;
    let mut first_sensor_ns: Option<u64> = None;
    let mut ready = false;
    let mut shutdown_since: Option<Instant> = None;
    let mut terminated = false;
    let mut failure: Option<String> = None;
    let mut health_seq_flags;

    loop {
        if terminated {
            std::thread::sleep(tick);
        } else if !idle(&waitset, tick) {
            terminated = true;
            failure.get_or_insert_with(|| "stopped by a termination request".to_owned());
        }
        let now = monotonic_ns();
        heartbeat_sub.drain_events();
        while let Some(hb) = heartbeat_sub.receive() {
            if let Some(w) = watched.get_mut(hb.process as usize) {
                // A heartbeat from a previous instance is not news.
                if w.pids.last() == Some(&hb.pid) {
                    w.health.on_beat(
                        Beat {
                            running: hb.state == run_state::RUNNING
                                || hb.state == run_state::FINISHED,
                            finished: hb.state == run_state::FINISHED,
                            window_latency_ns: hb.latency_window_max_ns,
                        },
                        now,
                    );
                    w.heartbeat = Some(hb);
                }
            }
        }
        nav_sub.drain_events();
        while let Some(nav) = nav_sub.receive() {
            if nav.header.is_end_of_stream() {
                nav_finished = true;
            } else {
                last_nav = Some(nav);
            }
        }
        if let Some(session) = session_sub.latest() {
            first_sensor_ns = Some(session.header.sensor_time_ns);
            if session.imu_rate_hz.is_finite() && session.imu_rate_hz > 0.0 {
                sensor_period_ns = (1e9 / session.imu_rate_hz) as u64;
            }
        }
        let late_ns = if options.judge_latency {
            (settings.late_latency_periods * sensor_period_ns as f64) as u64
        } else {
            u64::MAX
        };
        for &p in &children {
            let Some(w) = watched.get_mut(p as usize) else {
                continue;
            };
            if let Some(child) = w.child.as_mut()
                && child.poll_exit()
            {
                let clean = child.exited_cleanly();
                w.health.on_exit(clean, now);
                if !clean || !w.health.reported_finished() {
                    tracing::warn!(
                        process = process::name(p),
                        code = ?child.exit_code,
                        "exited before the end of its stream"
                    );
                    if shutdown_since.is_none() {
                        failure.get_or_insert_with(|| {
                            format!("{} exited (status {:?})", process::name(p), child.exit_code)
                        });
                    }
                }
            }
            w.health.tick(now, stall_ns, late_ns);
            w.count();
        }
        if let Some(me) = watched.get_mut(process::SUPERVISOR as usize) {
            me.health.tick(now, u64::MAX, u64::MAX);
            me.count();
        }

        ready |= children.iter().all(|p| {
            watched
                .get(*p as usize)
                .is_some_and(|w| matches!(w.health.state(), State::Ok | State::Late))
        });
        if !ready
            && shutdown_since.is_none()
            && wall.elapsed().as_secs_f64() > settings.start_timeout_s
        {
            failure.get_or_insert_with(|| "the pipeline did not connect in time".to_owned());
        }
        let all_finished = children.iter().all(|p| {
            watched
                .get(*p as usize)
                .is_some_and(|w| w.health.reported_finished())
        });
        if shutdown_since.is_none()
            && ((nav_finished && all_finished) || failure.is_some() || terminated)
        {
            shutdown_since = Some(Instant::now());
            if terminated || failure.is_some() {
                for w in &watched {
                    if let Some(c) = &w.child {
                        c.signal(Signal::SIGTERM);
                    }
                }
            }
        }
        health_seq_flags = if ready {
            system_flags::PIPELINE_READY
        } else {
            0
        };
        if shutdown_since.is_some() {
            health_seq_flags |= system_flags::SHUTTING_DOWN;
        }
        let mut health = Health {
            header: Header {
                sensor_time_ns: watched
                    .get(process::ACQUISITION as usize)
                    .and_then(|w| w.heartbeat)
                    .map_or(0, |hb| hb.header.sensor_time_ns),
                origin_ns: now,
                ..Header::default()
            },
            flags: health_seq_flags,
            ..Health::default()
        };
        for (k, w) in watched.iter().enumerate() {
            if let Some(s) = health.states.get_mut(k) {
                *s = wire_state(w.health.state());
            }
            if let Some(r) = health.restarts.get_mut(k) {
                *r = u32::try_from(w.pids.len().saturating_sub(1)).unwrap_or(0);
            }
        }
        let _ = health_pub.publish(health);

        let alive = watched
            .iter()
            .filter_map(|w| w.child.as_ref())
            .filter(|c| !c.exited)
            .count();
        if alive == 0 && !options.children.is_empty() {
            break;
        }
        if let Some(since) = shutdown_since {
            let grace = Duration::from_secs_f64(settings.shutdown_timeout_s);
            let elapsed = since.elapsed();
            for w in &watched {
                if let Some(c) = &w.child {
                    if elapsed > grace * 2 {
                        c.signal(Signal::SIGKILL);
                    } else if elapsed > grace {
                        c.signal(Signal::SIGTERM);
                    }
                }
            }
        }
    }

    // Anything that died left its iceoryx2 node behind: clean it up.
    let _ = node.try_cleanup_dead_nodes();
    let end_ns = monotonic_ns();
    if failure.is_none()
        && let Some(me) = watched.get_mut(process::SUPERVISOR as usize)
    {
        me.health.on_beat(
            Beat {
                running: true,
                finished: true,
                window_latency_ns: 0,
            },
            end_ns,
        );
        me.health.on_exit(true, end_ns);
    }
    for w in &mut watched {
        w.health.close(end_ns);
    }
    let mut summary = new_summary(&options.source, domain.delivery().name());
    summary.wall_time_s = wall.elapsed().as_secs_f64();
    if let Some(nav) = last_nav {
        summary.distance_m = nav.distance_m;
        summary.steps = nav.steps;
        summary.end_east_m = nav.east_m;
        summary.end_north_m = nav.north_m;
        summary.end_up_m = nav.up_m;
    }
    for (k, w) in watched.iter().enumerate() {
        let Ok(p) = u32::try_from(k) else { continue };
        let record = ProcessRecord {
            health: &w.health,
            heartbeat: w.heartbeat.as_ref(),
            pids: &w.pids,
            exit_code: w.child.as_ref().and_then(|c| c.exit_code),
            state_counts: &w.counts,
            start_ns,
        };
        let entry = process_summary(&record);
        if p != process::SUPERVISOR {
            summary
                .latency
                .insert(process::name(p).to_owned(), entry.latency);
        }
        summary.samples_dropped += entry.samples_dropped;
        summary.processes.insert(process::name(p).to_owned(), entry);
    }
    if let Some(hb) = watched
        .get(process::ACQUISITION as usize)
        .and_then(|w| w.heartbeat)
    {
        summary.samples_in = hb.samples_in;
        summary.rows_rejected = hb.rows_rejected;
        if let Some(first) = first_sensor_ns {
            summary.duration_s = hb.header.sensor_time_ns.saturating_sub(first) as f64 * 1e-9;
        }
    }
    if let Some(dir) = &options.out_dir {
        if let Ok(text) = std::fs::read_to_string(dir.join(REJECTED_ROWS_FILE)) {
            summary.rejected_rows = text.lines().map(str::to_owned).collect();
        }
        summary.write(dir).map_err(RunError::Summary)?;
    }
    let success = failure.is_none();
    Ok(Outcome {
        summary,
        success,
        failure,
    })
}

/// Where acquisition lists the rows it rejected (file:line: reason).
pub use pns_formats::REJECTED_ROWS_FILE;
