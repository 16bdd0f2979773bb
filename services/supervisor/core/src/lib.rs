//! Supervision as pure code: what state each process is in, from its
//! heartbeats, its exit and the time (given as data).

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("supervisor setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// Supervisor settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct SupervisorSettings {
    /// Period of the supervisor's checks and `health` samples, ms.
    pub tick_ms: u64,
    /// A process with no heartbeat for this many heartbeat periods is stalled.
    pub stall_heartbeats: f64,
    /// A process whose end-to-end latency exceeds this many sensor periods is late.
    pub late_latency_periods: f64,
    /// How long the pipeline may take to connect before the run is abandoned, s.
    pub start_timeout_s: f64,
    /// How long processes get to exit after a termination request before SIGKILL, s.
    pub shutdown_timeout_s: f64,
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        Self {
            tick_ms: 20,
            stall_heartbeats: 3.0,
            late_latency_periods: 5.0,
            start_timeout_s: 20.0,
            shutdown_timeout_s: 3.0,
        }
    }
}

impl SupervisorSettings {
    /// How long a stage that finished its stream keeps its publishers for
    /// its consumer before it exits anyway.
    pub fn linger_limit(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.start_timeout_s.max(10.0) * 3.0)
    }

    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        if !(1..=1000).contains(&self.tick_ms) {
            return Err(OutOfRange("supervisor.tick_ms", "1..1000"));
        }
        if !(self.stall_heartbeats >= 1.0) {
            return Err(OutOfRange("supervisor.stall_heartbeats", ">= 1"));
        }
        if !(self.late_latency_periods > 0.0) {
            return Err(OutOfRange("supervisor.late_latency_periods", "> 0"));
        }
        if !(self.start_timeout_s > 0.0 && self.shutdown_timeout_s > 0.0) {
            return Err(OutOfRange(
                "supervisor.start_timeout_s/shutdown_timeout_s",
                "> 0",
            ));
        }
        Ok(())
    }
}

/// Health of a process as the supervisor judges it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Not yet running.
    Starting,
    /// Keeping up.
    Ok,
    /// Latency above threshold.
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

/// The health state machine of one process.
#[derive(Debug, Clone)]
pub struct ProcessHealth {
    state: State,
    since_ns: u64,
    last_beat_ns: Option<u64>,
    last_window_latency_ns: u64,
    reported_finished: bool,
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
            last_window_latency_ns: 0,
            reported_finished: false,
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

    /// Time spent in `state` up to the last update, ns.
    pub fn time_in(&self, state: State) -> u64 {
        self.time_in_state_ns
            .get(index(state))
            .copied()
            .unwrap_or(0)
    }

    /// True once the process said it finished its stream.
    pub fn reported_finished(&self) -> bool {
        self.reported_finished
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
        if self.transitions.len() < 10_000 {
            self.transitions.push(Transition {
                t_ns: now_ns,
                state,
            });
        }
    }

    /// A heartbeat arrived.
    pub fn on_beat(&mut self, beat: Beat, now_ns: u64) {
        self.last_beat_ns = Some(now_ns);
        self.last_window_latency_ns = beat.window_latency_ns;
        self.reported_finished |= beat.finished;
        if matches!(self.state, State::Dead | State::Failed | State::Finished) {
            return;
        }
        if beat.running && self.state == State::Starting {
            self.set(State::Ok, now_ns);
        }
    }

    /// The process exited (`clean`: status 0).
    pub fn on_exit(&mut self, clean: bool, now_ns: u64) {
        let next = if clean && self.reported_finished {
            State::Finished
        } else {
            State::Dead
        };
        self.set(next, now_ns);
    }

    /// Re-evaluates timing: `stall_ns` without heartbeat is stalled, a
    /// window latency above `late_ns` is late.
    pub fn tick(&mut self, now_ns: u64, stall_ns: u64, late_ns: u64) -> State {
        if matches!(
            self.state,
            State::Starting | State::Dead | State::Failed | State::Finished
        ) {
            self.set(self.state, now_ns);
            return self.state;
        }
        let silent = self
            .last_beat_ns
            .is_none_or(|t| now_ns.saturating_sub(t) > stall_ns);
        let next = if silent {
            State::Stalled
        } else if self.last_window_latency_ns > late_ns {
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn beat(running: bool) -> Beat {
        Beat {
            running,
            finished: false,
            window_latency_ns: MS,
        }
    }

    #[test]
    fn a_process_becomes_ok_when_it_reports_running() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(false), 10 * MS);
        assert_eq!(h.tick(20 * MS, 300 * MS, 50 * MS), State::Starting);
        h.on_beat(beat(true), 30 * MS);
        assert_eq!(h.tick(40 * MS, 300 * MS, 50 * MS), State::Ok);
    }

    #[test]
    fn silence_is_a_stall_and_a_beat_ends_it() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 0);
        assert_eq!(h.tick(299 * MS, 300 * MS, 50 * MS), State::Ok);
        assert_eq!(h.tick(301 * MS, 300 * MS, 50 * MS), State::Stalled);
        h.on_beat(beat(true), 400 * MS);
        assert_eq!(h.tick(401 * MS, 300 * MS, 50 * MS), State::Ok);
        let states: Vec<State> = h.transitions().iter().map(|t| t.state).collect();
        assert_eq!(
            states,
            vec![State::Starting, State::Ok, State::Stalled, State::Ok]
        );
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
        assert_eq!(h.tick(10 * MS, 300 * MS, 50 * MS), State::Late);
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
    fn time_in_state_adds_up() {
        let mut h = ProcessHealth::new(0);
        h.on_beat(beat(true), 100 * MS);
        h.tick(100 * MS, 300 * MS, 50 * MS);
        h.close(1000 * MS);
        assert_eq!(h.time_in(State::Starting), 100 * MS);
        assert_eq!(h.time_in(State::Ok), 900 * MS);
    }
}
