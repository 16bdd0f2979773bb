//! Supervision as pure code: what state each process is in, from its
//! heartbeats, its exit and the time (all given as data), and when a dead
//! process is restarted or given up on.
//!
//! - [`ProcessHealth`]: the state machine of one process (starting → ok ⇄
//!   late / stalled → dead → restarted → ok, or finished, or failed).
//! - [`RestartPolicy`]: exponential back-off over consecutive crashes, and
//!   giving up on a process that never stays up.
//! - [`Thresholds`]: the timing limits, in wall time, derived from the
//!   sensor period.

mod restart;

pub use restart::{Decision, RestartPolicy, RestartSettings};

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("supervisor setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// Supervisor settings.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct SupervisorSettings {
    /// Period of the supervisor's checks and `health` samples, ms (1..1000).
    pub tick_ms: u64,
    /// A process silent (no heartbeat) for this many sensor periods is stalled (1..1000).
    pub stall_periods: f64,
    /// A process whose end-to-end latency exceeds this many sensor periods is late (1..1000).
    pub late_latency_periods: f64,
    /// A stage's input topic missing for this many sensor periods is a
    /// deadline miss (paced runs; counted by the stage, shown in the summary).
    /// Navigation, woken every few heading samples, adds that cadence (1..1000).
    pub deadline_periods: f64,
    /// Without pacing (`--speed max`) sensor periods mean nothing: a process
    /// silent this long is stalled, ms (1..600000).
    pub unpaced_stall_ms: u64,
    /// How long the pipeline may take to connect before the run is abandoned, s (0.1..600).
    pub start_timeout_s: f64,
    /// How long processes get to exit after a termination request before SIGKILL, s (0.1..600).
    pub shutdown_timeout_s: f64,
    /// The `pns` executable the processes are started from; empty: the
    /// supervisor's own (the installed or built binary that runs `pns run`).
    pub program: String,
    /// A command the processes are started through, `program` and its
    /// arguments after it: e.g. `["qemu-aarch64", "-L",
    /// "/usr/aarch64-linux-gnu"]` runs an aarch64 build on another machine
    /// without a binfmt_misc handler; empty: started directly.
    pub launcher: Vec<String>,
    /// Restarting dead processes.
    pub restart: RestartSettings,
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        Self {
            tick_ms: 10,
            stall_periods: 3.0,
            late_latency_periods: 5.0,
            deadline_periods: 5.0,
            unpaced_stall_ms: 500,
            start_timeout_s: 20.0,
            shutdown_timeout_s: 3.0,
            program: String::new(),
            launcher: Vec::new(),
            restart: RestartSettings::default(),
        }
    }
}

impl SupervisorSettings {
    /// How long a stage that finished its stream keeps its publishers for
    /// its consumer before it exits anyway.
    pub fn linger_limit(&self) -> std::time::Duration {
        seconds(self.start_timeout_s.max(10.0) * 3.0)
    }

    /// `start_timeout_s` as a duration (an invalid value, which
    /// [`Self::validate`] refuses, is taken as the longest allowed).
    pub fn start_timeout(&self) -> std::time::Duration {
        seconds(self.start_timeout_s)
    }

    /// `shutdown_timeout_s` as a duration (as [`Self::start_timeout`]).
    pub fn shutdown_timeout(&self) -> std::time::Duration {
        seconds(self.shutdown_timeout_s)
    }

    /// The timing limits for a sensor period of `sensor_period_ns` and
    /// heartbeats every `heartbeat_ns`; `paced`: the run follows a clock
    /// (live sensors, `--speed realtime|Nx`), so latency means something.
    pub fn thresholds(&self, sensor_period_ns: u64, heartbeat_ns: u64, paced: bool) -> Thresholds {
        let periods = |n: f64| (n * sensor_period_ns as f64) as u64;
        // Never below a few heartbeats: a beat is at most one period late.
        let floor = heartbeat_ns.saturating_mul(5) / 2;
        let stall_ns = if paced {
            periods(self.stall_periods).max(floor)
        } else {
            self.unpaced_stall_ms.saturating_mul(1_000_000).max(floor)
        };
        Thresholds {
            stall_ns,
            late_ns: if paced {
                periods(self.late_latency_periods)
            } else {
                u64::MAX
            },
            restarted_hold_ns: self.restart.hold_ms.saturating_mul(1_000_000),
            exit_ns: u64::try_from(self.shutdown_timeout().as_nanos()).unwrap_or(u64::MAX),
        }
    }

    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        if !(1..=1000).contains(&self.tick_ms) {
            return Err(OutOfRange("supervisor.tick_ms", "1..1000"));
        }
        for (value, name) in [
            (self.stall_periods, "supervisor.stall_periods"),
            (self.late_latency_periods, "supervisor.late_latency_periods"),
            (self.deadline_periods, "supervisor.deadline_periods"),
        ] {
            if !(1.0..=1000.0).contains(&value) {
                return Err(OutOfRange(name, "1..1000 periods"));
            }
        }
        if !(1..=600_000).contains(&self.unpaced_stall_ms) {
            return Err(OutOfRange("supervisor.unpaced_stall_ms", "1..600000 ms"));
        }
        for (value, name) in [
            (self.start_timeout_s, "supervisor.start_timeout_s"),
            (self.shutdown_timeout_s, "supervisor.shutdown_timeout_s"),
        ] {
            if !(MIN_TIMEOUT_S..=MAX_TIMEOUT_S).contains(&value) {
                return Err(OutOfRange(name, "0.1..600 s"));
            }
        }
        if self.launcher.iter().any(|word| word.trim().is_empty()) {
            return Err(OutOfRange(
                "supervisor.launcher",
                "a command and its arguments, none of them empty",
            ));
        }
        self.restart.validate()
    }
}

/// The shortest start and shutdown timeouts, s.
const MIN_TIMEOUT_S: f64 = 0.1;
/// The longest start and shutdown timeouts, s.
const MAX_TIMEOUT_S: f64 = 600.0;

/// `s` seconds as a duration, never panicking: a value no validated
/// setting has (NaN, infinite, negative, beyond the longest timeout's few
/// multiples) is clamped into 0..an hour.
fn seconds(s: f64) -> std::time::Duration {
    let s = if s.is_nan() { MAX_TIMEOUT_S } else { s };
    std::time::Duration::try_from_secs_f64(s.clamp(0.0, 3600.0))
        .unwrap_or(std::time::Duration::from_secs(3600))
}

/// Timing limits in wall time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Thresholds {
    /// Silent this long: stalled, ns.
    pub stall_ns: u64,
    /// Window latency above this: late, ns (`u64::MAX`: never).
    pub late_ns: u64,
    /// A restarted process counts as restarted this long after it runs again, ns.
    pub restarted_hold_ns: u64,
    /// A process that reported the end of its stream may be silent this
    /// long while it exits, ns; longer, and it is stalled.
    pub exit_ns: u64,
}

/// Health of a process as the supervisor judges it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Not yet running.
    Starting,
    /// Keeping up.
    Ok,
    /// Latency above threshold, or held up by a stalled consumer.
    Late,
    /// Alive but silent.
    Stalled,
    /// Exited abnormally or its node died.
    Dead,
    /// Restarted, not yet back to ok.
    Restarted,
    /// Given up on after repeated crashes.
    Failed,
    /// Finished its stream and exited normally.
    Finished,
}

impl State {
    /// Every state.
    pub const ALL: [State; 8] = [
        State::Starting,
        State::Ok,
        State::Late,
        State::Stalled,
        State::Dead,
        State::Restarted,
        State::Failed,
        State::Finished,
    ];

    /// Name, as in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            State::Starting => "starting",
            State::Ok => "ok",
            State::Late => "late",
            State::Stalled => "stalled",
            State::Dead => "dead",
            State::Restarted => "restarted",
            State::Failed => "failed",
            State::Finished => "finished",
        }
    }

    /// The process is gone for good or for now (no heartbeat expected).
    pub fn is_down(self) -> bool {
        matches!(self, State::Dead | State::Failed | State::Finished)
    }
}

/// What a heartbeat says, in core terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Beat {
    /// The process reports it is connected and processing.
    pub running: bool,
    /// The process reports it finished its stream.
    pub finished: bool,
    /// Largest end-to-end latency since its previous heartbeat, ns.
    pub window_latency_ns: u64,
}

/// One state change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// When, ns (supervisor clock).
    pub t_ns: u64,
    /// The new state.
    pub state: State,
}

/// At most this many transitions are kept (a flapping process).
const MAX_TRANSITIONS: usize = 10_000;

/// The health state machine of one process.
#[derive(Debug, Clone)]
pub struct ProcessHealth {
    state: State,
    since_ns: u64,
    last_beat_ns: Option<u64>,
    running_since_ns: Option<u64>,
    last_window_latency_ns: u64,
    reported_finished: bool,
    restarted: bool,
    transitions: Vec<Transition>,
    time_in_state_ns: [u64; 8],
}

fn index(state: State) -> usize {
    State::ALL.iter().position(|s| *s == state).unwrap_or(0)
}

impl ProcessHealth {
    /// A process that starts at `now_ns`.
    pub fn new(now_ns: u64) -> Self {
        Self {
            state: State::Starting,
            since_ns: now_ns,
            last_beat_ns: None,
            running_since_ns: None,
            last_window_latency_ns: 0,
            reported_finished: false,
            restarted: false,
            transitions: vec![Transition {
                t_ns: now_ns,
                state: State::Starting,
            }],
            time_in_state_ns: [0; 8],
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Every state change so far.
    pub fn transitions(&self) -> &[Transition] {
        &self.transitions
    }

    /// Times the process entered `state`.
    pub fn entries(&self, state: State) -> usize {
        self.transitions.iter().filter(|t| t.state == state).count()
    }

    /// Time spent in `state` up to the last update, ns.
    pub fn time_in(&self, state: State) -> u64 {
        self.time_in_state_ns
            .get(index(state))
            .copied()
            .unwrap_or(0)
    }

    /// True once the current instance said it finished its stream.
    pub fn reported_finished(&self) -> bool {
        self.reported_finished
    }

    /// The current instance reports it is running (connected to its inputs).
    pub fn is_running(&self) -> bool {
        self.running_since_ns.is_some()
    }

    /// Since when the current instance has been running, ns.
    pub fn running_since_ns(&self) -> Option<u64> {
        self.running_since_ns
    }

    fn set(&mut self, state: State, now_ns: u64) {
        if state == self.state {
            return;
        }
        if let Some(t) = self.time_in_state_ns.get_mut(index(self.state)) {
            *t += now_ns.saturating_sub(self.since_ns);
        }
        self.state = state;
        self.since_ns = now_ns;
        if self.transitions.len() < MAX_TRANSITIONS {
            self.transitions.push(Transition {
                t_ns: now_ns,
                state,
            });
        }
    }

    /// A heartbeat of the current instance, sent at `sent_ns`. The newest
    /// beat sent counts: one read late or out of order is no news.
    pub fn on_beat(&mut self, beat: Beat, sent_ns: u64) {
        if self.state.is_down() {
            return;
        }
        self.last_beat_ns = Some(self.last_beat_ns.map_or(sent_ns, |t| t.max(sent_ns)));
        self.last_window_latency_ns = beat.window_latency_ns;
        self.reported_finished |= beat.finished;
        if beat.running && self.running_since_ns.is_none() {
            self.running_since_ns = Some(sent_ns);
            if self.state == State::Starting {
                self.set(State::Ok, sent_ns);
            }
        }
    }

    /// The process exited (`clean`: status 0), or its node was found dead
    /// (`clean` false).
    pub fn on_exit(&mut self, clean: bool, now_ns: u64) {
        if self.state.is_down() {
            return;
        }
        let next = if clean && self.reported_finished {
            State::Finished
        } else {
            State::Dead
        };
        self.running_since_ns = None;
        self.set(next, now_ns);
    }

    /// A new instance was started after a death.
    pub fn on_restart(&mut self, now_ns: u64) {
        self.last_beat_ns = None;
        self.running_since_ns = None;
        self.last_window_latency_ns = 0;
        self.reported_finished = false;
        self.restarted = true;
        self.set(State::Restarted, now_ns);
    }

    /// Given up on: it will not be restarted.
    pub fn on_give_up(&mut self, now_ns: u64) {
        self.running_since_ns = None;
        self.set(State::Failed, now_ns);
    }

    /// The process has been silent for longer than `stall_ns`.
    pub fn is_silent(&self, now_ns: u64, stall_ns: u64) -> bool {
        now_ns >= self.silent_from_ns(stall_ns)
    }

    /// The first moment at which, without another beat, the process is
    /// silent for longer than `stall_ns` (ns, supervisor clock).
    pub fn silent_from_ns(&self, stall_ns: u64) -> u64 {
        self.last_beat_ns
            .unwrap_or(self.since_ns)
            .saturating_add(stall_ns)
            .saturating_add(1)
    }

    /// Re-evaluates timing at `now_ns`. `held_up`: in lossless delivery a
    /// consumer downstream is stalled, so this process waits on it (late,
    /// not stalled itself).
    pub fn tick(&mut self, now_ns: u64, limits: Thresholds, held_up: bool) -> State {
        match self.state {
            State::Dead | State::Failed | State::Finished => return self.state,
            State::Starting => return self.state,
            State::Restarted => {
                // Back to normal once the new instance has run a while.
                let settled = self
                    .running_since_ns
                    .is_some_and(|t| now_ns.saturating_sub(t) >= limits.restarted_hold_ns);
                if !settled {
                    return self.state;
                }
            }
            _ => {}
        }
        let next = if self.is_silent(now_ns, limits.stall_ns) {
            if self.reported_finished && !self.is_silent(now_ns, limits.exit_ns) {
                // Its stream ended and it said so: it is exiting, and its
                // exit (seen a few ticks later) says how. One that does not
                // exit within the shutdown timeout is stalled.
                self.state
            } else if held_up {
                State::Late
            } else {
                State::Stalled
            }
        } else if self.last_window_latency_ns > limits.late_ns {
            State::Late
        } else {
            State::Ok
        };
        self.set(next, now_ns);
        self.state
    }

    /// Closes the books at `now_ns` (time in the current state counted).
    pub fn close(&mut self, now_ns: u64) {
        if let Some(t) = self.time_in_state_ns.get_mut(index(self.state)) {
            *t += now_ns.saturating_sub(self.since_ns);
        }
        self.since_ns = now_ns;
    }
}

/// How long a supervisor in a steady run may sleep from `now_ns`: until
/// `first_silent_ns`, the first moment a process could be judged silent
/// ([`ProcessHealth::silent_from_ns`]), but at least a `tick` (what a
/// look costs is the wake-up) and at most `longest` (or a tick, when the
/// tick is longer).
pub fn steady_sleep(
    first_silent_ns: u64,
    now_ns: u64,
    tick: std::time::Duration,
    longest: std::time::Duration,
) -> std::time::Duration {
    std::time::Duration::from_nanos(first_silent_ns.saturating_sub(now_ns))
        .min(longest)
        .max(tick)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    const LIMITS: Thresholds = Thresholds {
        stall_ns: 300 * MS,
        late_ns: 50 * MS,
        restarted_hold_ns: 1000 * MS,
        exit_ns: 3000 * MS,
    };

    fn beat(running: bool) -> Beat {
        Beat {
            running,
            finished: false,
            window_latency_ns: MS,
        }
    }

    /// The beat after the end of the stream.
    fn finished_beat() -> Beat {
        Beat {
            finished: true,
            ..beat(true)
        }
    }

    #[test]
    fn a_process_becomes_ok_when_it_reports_running() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(false), 10 * MS);
        assert_eq!(h.tick(20 * MS, LIMITS, false), State::Starting);
        h.on_beat(beat(true), 30 * MS);
        assert_eq!(h.tick(40 * MS, LIMITS, false), State::Ok);
    }

    #[test]
    fn silence_is_a_stall_and_a_beat_ends_it() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        assert_eq!(h.tick(299 * MS, LIMITS, false), State::Ok);
        assert_eq!(h.tick(301 * MS, LIMITS, false), State::Stalled);
        h.on_beat(beat(true), 400 * MS);
        assert_eq!(h.tick(401 * MS, LIMITS, false), State::Ok);
        let states: Vec<State> = h.transitions().iter().map(|t| t.state).collect();
        assert_eq!(
            states,
            vec![State::Starting, State::Ok, State::Stalled, State::Ok]
        );
        assert_eq!(h.entries(State::Stalled), 1);
    }

    #[test]
    fn silence_counts_from_the_newest_beat_sent_and_a_stale_one_is_no_news() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 100 * MS);
        // Read late, out of order: a beat sent earlier does not reset it.
        h.on_beat(beat(true), 20 * MS);
        assert!(!h.is_silent(400 * MS, LIMITS.stall_ns));
        assert!(h.is_silent(401 * MS, LIMITS.stall_ns));
        // The first moment a verdict could say so, to the nanosecond.
        let from = h.silent_from_ns(LIMITS.stall_ns);
        assert!(!h.is_silent(from - 1, LIMITS.stall_ns));
        assert!(h.is_silent(from, LIMITS.stall_ns));
        assert_eq!(h.tick(401 * MS, LIMITS, false), State::Stalled);
        // Before any beat, silence counts from the start.
        assert_eq!(
            ProcessHealth::new(5 * MS).silent_from_ns(LIMITS.stall_ns),
            5 * MS + LIMITS.stall_ns + 1
        );
    }

    #[test]
    fn a_steady_sleep_ends_when_a_stall_could_begin_within_a_tick_and_the_longest() {
        use std::time::Duration;
        let tick = Duration::from_millis(10);
        let longest = Duration::from_millis(50);
        assert_eq!(
            steady_sleep(130 * MS, 100 * MS, tick, longest),
            Duration::from_millis(30)
        );
        // Due within a tick, or already: a tick, as without the steady sleep.
        assert_eq!(steady_sleep(103 * MS, 100 * MS, tick, longest), tick);
        assert_eq!(steady_sleep(90 * MS, 100 * MS, tick, longest), tick);
        assert_eq!(steady_sleep(900 * MS, 100 * MS, tick, longest), longest);
        // A tick longer than the longest sleep is still the tick (no panic).
        let slow = Duration::from_millis(200);
        assert_eq!(steady_sleep(900 * MS, 100 * MS, slow, longest), slow);
        assert_eq!(steady_sleep(130 * MS, 100 * MS, slow, longest), slow);
    }

    #[test]
    fn a_process_waiting_on_a_stalled_consumer_is_late_not_stalled() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        assert_eq!(h.tick(400 * MS, LIMITS, true), State::Late);
    }

    #[test]
    fn a_process_silent_after_finishing_its_stream_is_exiting_not_stalled() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        h.on_beat(finished_beat(), 10 * MS);
        assert_eq!(h.tick(20 * MS, LIMITS, false), State::Ok);
        // Gone, and not yet reaped: silent past the stall limit.
        assert_eq!(h.tick(500 * MS, LIMITS, false), State::Ok);
        h.on_exit(true, 520 * MS);
        assert_eq!(h.state(), State::Finished);
        // One that never exits is stalled after the shutdown timeout.
        let mut hung = ProcessHealth::new(0);
        hung.on_beat(finished_beat(), 10 * MS);
        assert_eq!(hung.tick(3000 * MS, LIMITS, false), State::Ok);
        assert_eq!(hung.tick(3020 * MS, LIMITS, false), State::Stalled);
        // Without the end of its stream the same silence is a stall.
        let mut g = ProcessHealth::new(0);
        g.on_beat(beat(true), 10 * MS);
        assert_eq!(g.tick(500 * MS, LIMITS, false), State::Stalled);
    }

    #[test]
    fn high_latency_is_late() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(
            Beat {
                running: true,
                finished: false,
                window_latency_ns: 80 * MS,
            },
            0,
        );
        assert_eq!(h.tick(10 * MS, LIMITS, false), State::Late);
    }

    #[test]
    fn a_clean_exit_after_finishing_is_finished_otherwise_dead() {
        let mut done = ProcessHealth::new(0);
        done.on_beat(
            Beat {
                running: true,
                finished: true,
                window_latency_ns: 0,
            },
            MS,
        );
        done.on_exit(true, 2 * MS);
        assert_eq!(done.state(), State::Finished);
        let mut crashed = ProcessHealth::new(0);
        crashed.on_beat(beat(true), MS);
        crashed.on_exit(true, 2 * MS);
        assert_eq!(crashed.state(), State::Dead);
    }

    #[test]
    fn a_restarted_process_stays_restarted_until_it_has_run_a_while() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        h.on_exit(false, 100 * MS);
        assert_eq!(h.state(), State::Dead);
        // A late heartbeat of the dead instance changes nothing.
        h.on_beat(beat(true), 101 * MS);
        assert_eq!(h.state(), State::Dead);
        h.on_restart(150 * MS);
        assert_eq!(h.tick(200 * MS, LIMITS, false), State::Restarted);
        h.on_beat(beat(true), 300 * MS);
        assert_eq!(h.tick(1200 * MS, LIMITS, false), State::Restarted);
        h.on_beat(beat(true), 1250 * MS);
        assert_eq!(h.tick(1301 * MS, LIMITS, false), State::Ok);
    }

    #[test]
    fn a_restarted_process_that_never_beats_stays_restarted() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        h.on_exit(false, 10 * MS);
        h.on_restart(20 * MS);
        assert_eq!(h.tick(5000 * MS, LIMITS, false), State::Restarted);
        h.on_give_up(6000 * MS);
        assert_eq!(h.state(), State::Failed);
    }

    #[test]
    fn time_in_state_adds_up() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 100 * MS);
        h.tick(100 * MS, LIMITS, false);
        h.close(1000 * MS);
        assert_eq!(h.time_in(State::Starting), 100 * MS);
        assert_eq!(h.time_in(State::Ok), 900 * MS);
    }

    #[test]
    fn thresholds_follow_the_sensor_period_with_a_heartbeat_floor() {
        let s = SupervisorSettings::default();
        let t = s.thresholds(10 * MS, 10 * MS, true);
        assert_eq!(t.stall_ns, 30 * MS);
        assert_eq!(t.late_ns, 50 * MS);
        // 1 kHz sensors with 10 ms heartbeats: silence is judged on beats.
        let fast = s.thresholds(MS, 10 * MS, true);
        assert_eq!(fast.stall_ns, 25 * MS);
        let unpaced = s.thresholds(10 * MS, 10 * MS, false);
        assert_eq!(unpaced.stall_ns, 500 * MS);
        assert_eq!(unpaced.late_ns, u64::MAX);
    }

    #[test]
    fn bad_settings_name_themselves() {
        let s = SupervisorSettings {
            stall_periods: 0.5,
            ..SupervisorSettings::default()
        };
        assert_eq!(
            s.validate(),
            Err(SettingsError::OutOfRange(
                "supervisor.stall_periods",
                "1..1000 periods"
            ))
        );
    }

    #[test]
    fn no_timeout_is_infinite_and_none_can_panic() {
        for bad in [f64::INFINITY, 1e20, f64::NAN, -1.0, 0.0] {
            for s in [
                SupervisorSettings {
                    start_timeout_s: bad,
                    ..SupervisorSettings::default()
                },
                SupervisorSettings {
                    shutdown_timeout_s: bad,
                    ..SupervisorSettings::default()
                },
            ] {
                let e = s.validate().unwrap_err().to_string();
                assert!(e.contains("_timeout_s") && e.contains("0.1..600 s"), "{e}");
                // What the stages and the supervisor make of them anyway.
                assert!(s.linger_limit() <= std::time::Duration::from_secs(3600));
                assert!(s.start_timeout() <= std::time::Duration::from_secs(3600));
                let _ = s.thresholds(10 * MS, 10 * MS, false);
            }
        }
        let huge = SupervisorSettings {
            unpaced_stall_ms: u64::MAX,
            restart: RestartSettings {
                hold_ms: u64::MAX,
                ..RestartSettings::default()
            },
            ..SupervisorSettings::default()
        };
        assert!(huge.validate().is_err());
        let t = huge.thresholds(10 * MS, 10 * MS, false);
        assert_eq!((t.stall_ns, t.restarted_hold_ns), (u64::MAX, u64::MAX));
    }
}
