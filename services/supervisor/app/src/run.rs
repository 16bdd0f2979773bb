//! The supervisor process: starts the pipeline, watches its timing every
//! tick, restarts what dies, publishes `health`, and writes `summary.json`.

use crate::children::{
    ChildSpec, EXIT_BAD_INPUT, Exit, ReapedCpu, Running, own_usage, peak_rss_kib,
};
use crate::summary::{ProcessRecord, new_summary, process_summary};
use nix::sys::signal::Signal;
use pns_config::PnsConfig;
use pns_formats::{NavResume, Resume, Summary, heading_from_wire};
use pns_ipc::clock::monotonic_ns;
use pns_ipc::{
    CallbackProgression, Domain, IpcError, Node, NodeState, NodeView, Service, TopicService,
    WaitSetBuilder,
};
use pns_msgs::{
    Baro, Gnss, Header, Heading, Health, Heartbeat, Imu, Nav, Session, Step, health_state, process,
    run_state, system_flags,
};
use pns_supervisor_core::{Beat, Decision, ProcessHealth, RestartPolicy, State, Thresholds};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the supervisor is asked to run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The pipeline processes, upstream first.
    pub children: Vec<ChildSpec>,
    /// Where `summary.json` (and resume files) go.
    pub out_dir: Option<PathBuf>,
    /// The source, as in the summary.
    pub source: String,
    /// The run follows a clock (live sensors, `--speed realtime|Nx`): timing
    /// is judged in sensor periods. As-fast-as-possible runs queue by design.
    pub paced: bool,
    /// Where to store, at every tick, how many samples acquisition has
    /// read (for a progress bar); None: nobody watches.
    pub progress: Option<pns_ipc::Progress>,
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
    /// Another system runs under the same service prefix: its stages would
    /// read our samples and ours theirs.
    #[error(
        "another PNS system is running under the service prefix \"{prefix}\" (it holds the prefix lock); stop it or choose another --prefix"
    )]
    PrefixInUse {
        /// The prefix.
        prefix: String,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// What happened.
    pub summary: Summary,
    /// Every process finished its stream and exited normally (restarts
    /// that recovered included).
    pub success: bool,
    /// Why not, when not.
    pub failure: Option<String>,
}

mod lifecycle;
mod notify;

use lifecycle::{HealthOut, Inputs};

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

/// One supervised process.
struct Watched {
    spec: Option<ChildSpec>,
    health: ProcessHealth,
    policy: RestartPolicy,
    child: Option<Running>,
    heartbeat: Option<Heartbeat>,
    pids: Vec<u32>,
    restart_at_ns: Option<u64>,
    last_exit_code: Option<i32>,
    /// How each instance that did not finish ended, in order.
    deaths: Vec<String>,
    /// The counts of the instances before the current one (their last
    /// heartbeats), and the pid of the last one of them counted.
    carried: Carried,
    carried_pid: Option<u32>,
    max_lag_samples: u64,
    counts: [(State, u64); 8],
    /// CPU time of its reaped instances, s.
    cpu_s: f64,
    /// Peak resident memory of its largest instance, KiB (as last read).
    peak_rss_kib: Option<u64>,
}

impl Watched {
    fn new(config: &PnsConfig, now: u64) -> Self {
        Self {
            spec: None,
            health: ProcessHealth::new(now),
            policy: RestartPolicy::new(config.supervisor.restart, now),
            child: None,
            heartbeat: None,
            pids: Vec::new(),
            restart_at_ns: None,
            last_exit_code: None,
            deaths: Vec::new(),
            carried: Carried::default(),
            carried_pid: None,
            max_lag_samples: 0,
            counts: State::ALL.map(|s| (s, 0)),
            cpu_s: 0.0,
            peak_rss_kib: None,
        }
    }

    fn count(&mut self) {
        let state = self.health.state();
        if let Some(c) = self.counts.iter_mut().find(|(s, _)| *s == state) {
            c.1 += 1;
        }
    }

    fn alive(&self) -> bool {
        self.child.as_ref().is_some_and(|c| !c.exited)
    }

    /// Before a restart: the dead instance's last heartbeat joins the
    /// counts carried over (once, however often it crashed since).
    fn carry(&mut self) {
        if let Some(hb) = self.heartbeat
            && self.carried_pid != Some(hb.pid)
        {
            self.carried.add(&hb);
            self.carried_pid = Some(hb.pid);
        }
    }

    /// The last heartbeat with the counts of the whole run: every
    /// instance's, not only the last one's (a restarted process counts
    /// from 0).
    fn run_heartbeat(&self) -> Option<Heartbeat> {
        let current = self.heartbeat.filter(|hb| self.carried_pid != Some(hb.pid));
        let mut hb = self.heartbeat?;
        let mut total = self.carried;
        if let Some(current) = &current {
            total.add(current);
        }
        hb.samples_in = total.samples_in;
        hb.samples_out = total.samples_out;
        hb.samples_dropped = total.samples_dropped;
        hb.deadline_misses = total.deadline_misses;
        Some(hb)
    }
}

/// Counts of a process's instances that are gone.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Carried {
    samples_in: u64,
    samples_out: u64,
    samples_dropped: u64,
    deadline_misses: u64,
}

impl Carried {
    fn add(&mut self, hb: &Heartbeat) {
        self.samples_in = self.samples_in.saturating_add(hb.samples_in);
        self.samples_out = self.samples_out.saturating_add(hb.samples_out);
        self.samples_dropped = self.samples_dropped.saturating_add(hb.samples_dropped);
        self.deadline_misses = self.deadline_misses.saturating_add(hb.deadline_misses);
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

/// Processes in pipeline order: each consumes what the previous ones publish.
const PIPELINE: [u32; 3] = [process::ACQUISITION, process::HEADING, process::NAVIGATION];

/// Every process the supervisor may start: the pipeline, and the bridge to
/// the team's link (which reads the pipeline as a tool does: nothing waits
/// for it, and nothing of the pipeline's judgement depends on it).
const CHILDREN: [u32; 4] = [
    process::ACQUISITION,
    process::HEADING,
    process::NAVIGATION,
    process::BRIDGE,
];

/// The supervisor's view of the run.
struct Supervisor<'a> {
    config: &'a PnsConfig,
    options: &'a RunOptions,
    node_prefix: String,
    watched: Vec<Watched>,
    start_ns: u64,
    lossless: bool,
    sensor_period_ns: u64,
    first_sensor_ns: Option<u64>,
    last_nav: Option<Nav>,
    nav_finished: bool,
    ready: bool,
    shutdown_since: Option<Instant>,
    failure: Option<String>,
    /// The first panic or crash of a process: the run failed, though it
    /// goes on (restarts, the rest of the pipeline) as after any death.
    bug: Option<String>,
    /// Tells each reaped child's CPU time apart.
    reaped_cpu: ReapedCpu,
    /// When the children's peak memory was last read.
    memory_read_ns: u64,
}

impl Supervisor<'_> {
    fn get(&self, p: u32) -> Option<&Watched> {
        self.watched.get(p as usize)
    }

    fn get_mut(&mut self, p: u32) -> Option<&mut Watched> {
        self.watched.get_mut(p as usize)
    }

    fn children(&self) -> impl Iterator<Item = u32> + '_ {
        self.options.children.iter().map(|c| c.process)
    }

    fn spawn(&mut self, p: u32, resume: Option<&Path>) -> Result<(), RunError> {
        let Some(w) = self.get_mut(p) else {
            return Ok(());
        };
        let Some(spec) = w.spec.clone() else {
            return Ok(());
        };
        let mut spec = spec;
        if let Some(path) = resume {
            spec.args
                .extend(["--resume".to_owned(), path.display().to_string()]);
        }
        let running = Running::spawn(&spec).map_err(|source| RunError::Spawn {
            process: process::name(p),
            source,
        })?;
        tracing::info!(process = process::name(p), pid = running.pid, "started");
        w.pids.push(running.pid);
        w.child = Some(running);
        Ok(())
    }

    fn on_heartbeat(&mut self, hb: Heartbeat, now: u64) {
        let Some(w) = self.get_mut(hb.process) else {
            return;
        };
        // A heartbeat from a previous instance is not news.
        if w.pids.last() != Some(&hb.pid) {
            return;
        }
        // Silence counts from when the beat was sent, not from when this
        // loop, late on a loaded machine, got to read it.
        let sent = match hb.header.publish_ns {
            0 => now,
            t => t.min(now),
        };
        w.health.on_beat(
            Beat {
                running: hb.state == run_state::RUNNING || hb.state == run_state::FINISHED,
                finished: hb.state == run_state::FINISHED,
                window_latency_ns: hb.latency_window_max_ns,
            },
            sent,
        );
        w.heartbeat = Some(hb);
    }

    /// Reaps exited children; decides restarts. Returns true when a process
    /// died (its iceoryx2 resources need cleaning).
    fn reap(&mut self, now: u64) -> bool {
        let shutting_down = self.shutdown_since.is_some();
        let mut died = false;
        for p in CHILDREN {
            let Some(w) = self.watched.get_mut(p as usize) else {
                continue;
            };
            let Some(child) = w.child.as_mut() else {
                continue;
            };
            if !child.poll_exit() {
                continue;
            }
            w.cpu_s += self.reaped_cpu.of_the_reaped();
            let clean = child.exited_cleanly();
            let exit = child.exit().unwrap_or(Exit::Failed(-1));
            w.last_exit_code = child.exit_code;
            w.health.on_exit(clean, now);
            if w.health.state() == State::Finished {
                continue;
            }
            died = true;
            let name = process::name(p);
            w.deaths.push(exit.describe());
            if exit.is_bug() {
                // A panic or a crash is a bug: whatever it published may be
                // wrong, and a restart that recovers does not make it right.
                tracing::error!("{name} {}", exit.describe());
                self.bug
                    .get_or_insert_with(|| format!("{name} {}", exit.describe()));
            }
            if shutting_down {
                continue;
            }
            tracing::warn!(process = name, "died: {}", exit.describe());
            // The team's link is not the navigation: a bridge that refuses
            // its settings or keeps crashing is given up on, and the
            // pipeline runs on without it.
            let auxiliary = !PIPELINE.contains(&p);
            if exit == Exit::BadInput && auxiliary {
                w.health.on_give_up(now);
                tracing::warn!(
                    process = name,
                    "refused its settings: given up, the pipeline runs on"
                );
                continue;
            }
            if exit == Exit::BadInput {
                // It refused its input or settings: the same again next time.
                w.health.on_give_up(now);
                self.failure.get_or_insert_with(|| {
                    format!("{name} refused its input (status {EXIT_BAD_INPUT})")
                });
                continue;
            }
            match w.policy.on_crash(now) {
                Decision::Restart { at_ns } => w.restart_at_ns = Some(at_ns),
                Decision::GiveUp => {
                    w.health.on_give_up(now);
                    tracing::error!(
                        process = name,
                        crashes = w.policy.consecutive_crashes(),
                        "keeps crashing: given up"
                    );
                    if auxiliary {
                        continue;
                    }
                    self.failure.get_or_insert_with(|| {
                        format!(
                            "{name} failed: died {} times in a row (last: {})",
                            w.policy.consecutive_crashes(),
                            exit.describe()
                        )
                    });
                }
            }
        }
        died
    }

    /// What the dead instance of `p` leaves to its successor.
    fn resume_of(&self, p: u32) -> Resume {
        let hb = self.get(p).and_then(|w| w.heartbeat);
        let mut resume = Resume {
            after_sensor_ns: hb
                .map(|h| h.header.sensor_time_ns)
                .filter(|t| *t > 0 && p == process::ACQUISITION),
            after_input_seq: hb
                .filter(|h| h.samples_in > 0 && p != process::ACQUISITION)
                .map(|h| h.last_input_seq),
            ..Resume::default()
        };
        if p == process::HEADING {
            resume.heading = hb.map(|h| heading_from_wire(&h.resume));
        }
        if p == process::NAVIGATION
            && let Some(nav) = self.last_nav
        {
            resume.navigation = Some(NavResume {
                t_ns: nav.header.sensor_time_ns,
                east_m: nav.east_m,
                north_m: nav.north_m,
                up_m: nav.up_m,
                sigma_east_m: nav.sigma_east_m,
                sigma_north_m: nav.sigma_north_m,
                distance_m: nav.distance_m,
                steps: nav.steps,
                step_scale: (nav.step_scale, nav.step_scale_sigma),
            });
        }
        resume
    }

    /// Starts again every process whose back-off has passed.
    fn restart_due(&mut self, now: u64) -> Result<(), RunError> {
        if self.shutdown_since.is_some() {
            return Ok(());
        }
        for p in CHILDREN {
            let due = self
                .get(p)
                .and_then(|w| w.restart_at_ns)
                .is_some_and(|at| now >= at);
            if !due {
                continue;
            }
            let resume = self.resume_of(p);
            // The bridge carries nothing over: it sends the newest state.
            let path = self
                .options
                .out_dir
                .as_ref()
                .filter(|_| PIPELINE.contains(&p))
                .map(|dir| dir.join(format!("resume-{}.toml", process::name(p))));
            let path = match path.map(|path| resume.write(&path).map(|()| path)) {
                Some(Ok(path)) => Some(path),
                Some(Err(e)) => {
                    tracing::warn!("{e}: restarting {} from scratch", process::name(p));
                    None
                }
                None => None,
            };
            if let Some(w) = self.get_mut(p) {
                w.carry();
            }
            self.spawn(p, path.as_deref())?;
            if let Some(w) = self.get_mut(p) {
                w.restart_at_ns = None;
                w.health.on_restart(now);
                w.policy.on_restarted(now);
            }
        }
        Ok(())
    }

    /// The node of `p` is registered dead in iceoryx2 (a process that is
    /// not our child, or whose exit we have not seen yet).
    fn node_is_dead<S: Service>(&self, domain: &Domain, p: u32) -> bool {
        let name = format!("{}{}", self.node_prefix, process::name(p));
        node_registered_dead::<S>(domain, &name)
    }

    fn thresholds(&self) -> Thresholds {
        let heartbeat_ns = self
            .config
            .ipc
            .heartbeat_period_ms
            .saturating_mul(1_000_000);
        self.config
            .supervisor
            .thresholds(self.sensor_period_ns, heartbeat_ns, self.options.paced)
    }

    /// Each stage's lag behind acquisition, in sensor samples, from the
    /// sensor times of their last inputs.
    fn measure_lag(&mut self) {
        let Some(source_ns) = self
            .get(process::ACQUISITION)
            .and_then(|w| w.heartbeat)
            .map(|hb| hb.header.sensor_time_ns)
        else {
            return;
        };
        let period = self.sensor_period_ns.max(1);
        for p in [process::HEADING, process::NAVIGATION] {
            if let Some(w) = self.watched.get_mut(p as usize)
                && let Some(hb) = w.heartbeat
                && hb.state == run_state::RUNNING
                && hb.header.sensor_time_ns > 0
            {
                let lag = source_ns.saturating_sub(hb.header.sensor_time_ns) / period;
                w.max_lag_samples = w.max_lag_samples.max(lag);
            }
        }
    }

    /// Re-evaluates every process's timing, downstream first: in lossless
    /// delivery a stalled consumer holds up everything upstream of it,
    /// which is then late, not stalled.
    fn judge(&mut self, now: u64) {
        let limits = self.thresholds();
        let mut stalled_downstream = false;
        for p in PIPELINE.iter().rev() {
            let Some(w) = self.watched.get_mut(*p as usize) else {
                continue;
            };
            if w.spec.is_none() {
                continue;
            }
            let held_up = self.lossless && stalled_downstream;
            let state = w.health.tick(now, limits, held_up);
            stalled_downstream |= state == State::Stalled;
        }
        // Nothing waits for the bridge, and it waits for nothing.
        if let Some(w) = self.watched.get_mut(process::BRIDGE as usize)
            && w.spec.is_some()
        {
            w.health.tick(now, limits, false);
        }
        for w in &mut self.watched {
            w.count();
        }
    }

    /// `p` is failed, or cannot finish because something upstream failed
    /// and the rest upstream is done.
    fn orphaned(&self, p: u32) -> bool {
        let upstream: Vec<u32> = PIPELINE.iter().copied().take_while(|q| *q != p).collect();
        let state = |q: u32| self.get(q).map_or(State::Finished, |w| w.health.state());
        upstream.iter().any(|q| state(*q) == State::Failed)
            && upstream
                .iter()
                .all(|q| matches!(state(*q), State::Failed | State::Finished))
    }

    /// Every stage is done (the bridge follows the stages: it ends when
    /// navigation's stream does, or when the shutdown stops it).
    fn all_done(&self) -> bool {
        self.children().filter(|p| PIPELINE.contains(p)).all(|p| {
            self.get(p).is_some_and(|w| {
                matches!(w.health.state(), State::Finished | State::Failed)
                    || w.health.reported_finished()
            }) || self.orphaned(p)
        })
    }

    fn health_sample(&self, now: u64) -> Health {
        let mut flags = 0;
        if self.ready {
            flags |= system_flags::PIPELINE_READY;
        }
        if self.shutdown_since.is_some() {
            flags |= system_flags::SHUTTING_DOWN;
        }
        let mut health = Health {
            header: Header {
                sensor_time_ns: self
                    .get(process::ACQUISITION)
                    .and_then(|w| w.heartbeat)
                    .map_or(0, |hb| hb.header.sensor_time_ns),
                origin_ns: now,
                ..Header::default()
            },
            flags,
            ..Health::default()
        };
        for (k, w) in self.watched.iter().enumerate() {
            let absent = w.spec.is_none() && k != process::SUPERVISOR as usize;
            if let Some(s) = health.states.get_mut(k) {
                *s = if absent {
                    health_state::ABSENT
                } else {
                    wire_state(w.health.state())
                };
            }
            if let Some(r) = health.restarts.get_mut(k) {
                *r = w.policy.restarts();
            }
        }
        health
    }

    fn signal_all(&self, signal: Signal) {
        for w in &self.watched {
            if let Some(c) = &w.child {
                c.signal(signal);
            }
        }
    }
}

/// Whether a node of this name is registered dead in the domain.
fn node_registered_dead<S: Service>(domain: &Domain, name: &str) -> bool {
    let mut found = false;
    let _ = Node::<S>::list(domain.config(), |state| {
        let view = match &state {
            NodeState::Dead(view) => view.details().as_ref(),
            _ => None,
        };
        if view.is_some_and(|d| d.name().as_str() == name) {
            found = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    found
}

/// `Outcome::failure` of a run the user stopped (SIGINT, SIGTERM) and
/// nothing else failed: the command logs it as information, not an error.
pub const STOPPED_BY_REQUEST: &str = "stopped by a termination request";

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
    let node_name = format!("{}supervisor", domain.prefix());
    // Taken before anything is created and held to the end: of two
    // systems started at the same moment on one prefix, one is refused.
    let Some(_claim) = domain.claim_prefix()? else {
        return Err(RunError::PrefixInUse {
            prefix: domain.prefix().to_owned(),
        });
    };
    let node = domain.node::<S>(&node_name)?;
    let services = Services::open(domain, &node)?;
    // The stages' wake-up semaphores live as long as the run: a stage that
    // dies and restarts finds its writers still posting the same one, and
    // none is left behind (dropped at the end, they are removed).
    let _wakeups = stage_wakeups(domain)?;
    let inputs = Inputs::new(&services)?;
    let mut health = HealthOut {
        health: services.health.publisher()?,
        last_health: None,
    };
    let tick = Duration::from_millis(config.supervisor.tick_ms);
    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    // Heartbeats wake nobody; the tick reads them. In a lossless run
    // navigation's output is drained as it comes, so that it never waits
    // on us; a live one overwrites, and the tick reads it too (a listener
    // nobody drains costs navigation no system call).
    let nav_guard = match domain.delivery() {
        pns_ipc::Delivery::Lossless => Some(
            waitset
                .attach_notification(inputs.nav.listener())
                .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
        ),
        pns_ipc::Delivery::Live => None,
    };

    let mut sup = Supervisor::new(config, options, domain);
    // systemd's READY/STATUS/WATCHDOG/STOPPING; None outside a notify unit.
    let mut notifier = notify::Notifier::from_env(monotonic_ns());
    sup.start_children()?;
    let mut terminated = false;
    loop {
        let mut nav_notified = false;
        if terminated {
            std::thread::sleep(tick);
        } else {
            let now = monotonic_ns();
            let wake = pns_ipc::wait(&waitset, sup.sleep(now, tick), nav_guard.as_ref());
            nav_notified = wake.input_notified;
            if wake.stop {
                terminated = true;
                sup.failure
                    .get_or_insert_with(|| STOPPED_BY_REQUEST.to_owned());
            }
        }
        let now = monotonic_ns();
        inputs.read(&mut sup, now, nav_notified);
        sup.watch::<S>(domain, &node, now)?;
        sup.read_memory(now);
        sup.decide_shutdown(wall, terminated);
        health.publish(&sup, now);
        if let Some(notifier) = notifier.as_mut() {
            notifier.tick(&sup, now);
        }
        if let Some(progress) = &options.progress {
            sup.report_progress(progress);
        }
        if sup.enforce_shutdown() {
            break;
        }
    }
    // Anything that died left its iceoryx2 node behind: clean it up.
    let _ = node.try_cleanup_dead_nodes();
    sup.close();
    let failure = sup.failure.clone().or_else(|| sup.bug.clone());
    let summary = summarise(&sup, domain, wall.elapsed().as_secs_f64())?;
    Ok(Outcome {
        summary,
        success: failure.is_none(),
        failure,
    })
}

/// The wake-up semaphores of the topics the stages sleep on (none when
/// they sleep on iceoryx2's events).
fn stage_wakeups(domain: &Domain) -> Result<Vec<pns_ipc::wakeup::Wakeup>, IpcError> {
    pns_msgs::Topic::ALL
        .iter()
        .filter_map(|t| domain.wakeup_name(*t))
        .map(|name| pns_ipc::wakeup::Wakeup::owned(&name))
        .collect()
}

/// How often the children's peak memory is read (a file read per child).
const MEMORY_READ_NS: u64 = 1_000_000_000;

/// The longest the loop sleeps in a steady run: what a late verdict, a
/// reaped death (and so its restart) may wait beyond a tick at sensor
/// rates below 100 Hz (health at least this often; navigation takes half
/// a second without it for a supervisor gone).
const STEADY_SLEEP_MAX: Duration = Duration::from_millis(50);

impl Supervisor<'_> {
    /// How long the loop may sleep from `now`: a tick, or in a steady paced
    /// run (every process of the run ok, none starting, restarting or
    /// stopping, nothing failed) until the first moment one of them could
    /// be judged stalled, at most [`STEADY_SLEEP_MAX`]: about 40 % of the
    /// wake-ups of a 100 Hz run. A stall is seen when it begins; what only
    /// a look finds (a heartbeat that says late, an exit to reap) is seen
    /// up to that sleep later than on a tick (30 ms at 100 Hz).
    fn sleep(&self, now: u64, tick: Duration) -> Duration {
        let run = self.watched.iter().filter(|w| w.spec.is_some());
        let steady = self.options.paced
            && self.ready
            && self.shutdown_since.is_none()
            && self.failure.is_none()
            && self.bug.is_none()
            && run.clone().all(|w| w.health.state() == State::Ok);
        if !steady {
            return tick;
        }
        let stall_ns = self.thresholds().stall_ns;
        run.map(|w| w.health.silent_from_ns(stall_ns))
            .min()
            .map_or(tick, |first| {
                pns_supervisor_core::steady_sleep(first, now, tick, STEADY_SLEEP_MAX)
            })
    }

    /// Reads each running child's peak resident memory, once a second.
    fn read_memory(&mut self, now: u64) {
        if now.saturating_sub(self.memory_read_ns) < MEMORY_READ_NS {
            return;
        }
        self.memory_read_ns = now;
        for w in &mut self.watched {
            if let Some(kib) = w.child.as_ref().and_then(|c| peak_rss_kib(c.pid)) {
                w.peak_rss_kib = Some(w.peak_rss_kib.map_or(kib, |peak| peak.max(kib)));
            }
        }
    }

    /// Stores how many samples acquisition has read (restarts included).
    fn report_progress(&self, progress: &pns_ipc::Progress) {
        if let Some(hb) = self
            .get(process::ACQUISITION)
            .and_then(Watched::run_heartbeat)
        {
            progress.set(hb.samples_in);
        }
    }

    /// After a failure, the run is abandoned once nothing is left to
    /// finish: a process refused its input, the pipeline never connected,
    /// or what is still running cannot finish without the failed process.
    fn ready_to_abandon(&self) -> bool {
        if !self.ready {
            return true;
        }
        let refused = PIPELINE.iter().any(|p| {
            self.get(*p)
                .is_some_and(|w| w.last_exit_code == Some(EXIT_BAD_INPUT))
        });
        refused || self.all_done()
    }
}

fn summarise(sup: &Supervisor<'_>, domain: &Domain, wall_s: f64) -> Result<Summary, RunError> {
    let options = sup.options;
    let mut summary = new_summary(&options.source, domain.delivery().name());
    summary.wall_time_s = wall_s;
    if let Some(nav) = sup.last_nav {
        summary.take_last_nav(&nav);
    }
    for (k, w) in sup.watched.iter().enumerate() {
        let Ok(p) = u32::try_from(k) else { continue };
        // A process not part of this run (the bridge unless enabled).
        if w.spec.is_none() && p != process::SUPERVISOR {
            continue;
        }
        let heartbeat = w.run_heartbeat();
        // The supervisor's own usage is this process's; a child's, the
        // kernel's count of its reaped instances.
        let (cpu_s, peak_rss_kib) = if p == process::SUPERVISOR {
            own_usage().map_or((None, None), |(cpu, rss)| (Some(cpu), Some(rss)))
        } else if w.pids.is_empty() {
            (None, None)
        } else {
            (Some(w.cpu_s), w.peak_rss_kib)
        };
        let record = ProcessRecord {
            health: &w.health,
            heartbeat: heartbeat.as_ref(),
            pids: &w.pids,
            restarts: w.policy.restarts(),
            max_lag_samples: w.max_lag_samples,
            exit_code: w.last_exit_code,
            deaths: &w.deaths,
            state_counts: &w.counts,
            start_ns: sup.start_ns,
            cpu_s,
            peak_rss_kib,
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
    // Heading's last heartbeat carries the calibration of its last sample.
    if let Some(hb) = sup.get(process::HEADING).and_then(|w| w.heartbeat) {
        summary.take_calibration(&hb.calibration);
    }
    // A restarted acquisition carries on after the sensor time of its
    // predecessor's last heartbeat (`resume_of`), whose count is carried
    // over: every source sample is counted once.
    if let Some(hb) = sup
        .get(process::ACQUISITION)
        .and_then(Watched::run_heartbeat)
    {
        summary.samples_in = hb.samples_in;
        summary.rows_rejected = hb.rows_rejected;
        summary.fields_ignored = u64::from(hb.fields_ignored);
        if let Some(first) = sup.first_sensor_ns {
            summary.duration_s = hb.header.sensor_time_ns.saturating_sub(first) as f64 * 1e-9;
        }
    }
    if let Some(dir) = &options.out_dir {
        if let Ok(text) = std::fs::read_to_string(dir.join(REJECTED_ROWS_FILE)) {
            summary.rejected_rows = text.lines().map(str::to_owned).collect();
        }
        summary.write(dir).map_err(RunError::Summary)?;
    }
    Ok(summary)
}

/// Where acquisition lists the rows it rejected (file:line: reason).
pub use pns_formats::REJECTED_ROWS_FILE;
