//! When to restart a dead process: at once the first time, then with
//! exponential back-off while it keeps crashing soon after each start, and
//! never again once it crashed too many times in a row.

/// Restart settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct RestartSettings {
    /// Restart dead processes at all.
    pub enabled: bool,
    /// Delay before the first restart after a crash, ms (0..max_delay_ms).
    pub initial_delay_ms: u64,
    /// The delay doubles with each consecutive crash, up to this, ms (at most 600000).
    pub max_delay_ms: u64,
    /// Consecutive crashes after which the process is given up on (failed).
    pub max_consecutive_crashes: u32,
    /// An instance that ran this long resets the count of consecutive crashes, s (0.1..3600).
    pub stable_s: f64,
    /// A restarted process is reported `restarted` until it has run this long, ms (0..600000).
    pub hold_ms: u64,
}

impl Default for RestartSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            initial_delay_ms: 50,
            max_delay_ms: 5_000,
            max_consecutive_crashes: 5,
            stable_s: 10.0,
            hold_ms: 1_000,
        }
    }
}

impl RestartSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        use crate::SettingsError::OutOfRange;
        if self.initial_delay_ms > self.max_delay_ms || self.max_delay_ms > 600_000 {
            return Err(OutOfRange(
                "supervisor.restart.initial_delay_ms/max_delay_ms",
                "initial <= max <= 600000",
            ));
        }
        if self.max_consecutive_crashes == 0 {
            return Err(OutOfRange(
                "supervisor.restart.max_consecutive_crashes",
                ">= 1",
            ));
        }
        if !(0.1..=3600.0).contains(&self.stable_s) {
            return Err(OutOfRange("supervisor.restart.stable_s", "0.1..3600 s"));
        }
        if self.hold_ms > 600_000 {
            return Err(OutOfRange("supervisor.restart.hold_ms", "0..600000 ms"));
        }
        Ok(())
    }
}

/// What to do about a process that just died.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Start it again at this time, ns.
    Restart {
        /// When, ns (supervisor clock).
        at_ns: u64,
    },
    /// Do not restart it (restarts disabled, or it keeps crashing).
    GiveUp,
}

/// The restart bookkeeping of one process.
#[derive(Debug, Clone, PartialEq)]
pub struct RestartPolicy {
    settings: RestartSettings,
    started_ns: u64,
    consecutive: u32,
    restarts: u32,
}

impl RestartPolicy {
    /// A process started at `now_ns`.
    pub fn new(settings: RestartSettings, now_ns: u64) -> Self {
        Self {
            settings,
            started_ns: now_ns,
            consecutive: 0,
            restarts: 0,
        }
    }

    /// Restarts so far.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Crashes in a row (each soon after its start).
    pub fn consecutive_crashes(&self) -> u32 {
        self.consecutive
    }

    /// The process died at `now_ns`.
    pub fn on_crash(&mut self, now_ns: u64) -> Decision {
        let ran_s = now_ns.saturating_sub(self.started_ns) as f64 * 1e-9;
        if ran_s >= self.settings.stable_s {
            self.consecutive = 0;
        }
        self.consecutive = self.consecutive.saturating_add(1);
        if !self.settings.enabled || self.consecutive > self.settings.max_consecutive_crashes {
            return Decision::GiveUp;
        }
        let doubling = self.consecutive.saturating_sub(1).min(30);
        let delay_ms = self
            .settings
            .initial_delay_ms
            .saturating_mul(1u64 << doubling)
            .min(self.settings.max_delay_ms);
        Decision::Restart {
            at_ns: now_ns.saturating_add(delay_ms.saturating_mul(1_000_000)),
        }
    }

    /// The process was started again at `now_ns`.
    pub fn on_restarted(&mut self, now_ns: u64) {
        self.started_ns = now_ns;
        self.restarts = self.restarts.saturating_add(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;

    #[test]
    fn a_crash_loop_backs_off_then_gives_up() {
        let mut p = RestartPolicy::new(RestartSettings::default(), 0);
        let mut t = 0;
        let mut delays = Vec::new();
        loop {
            t += 10 * MS; // crashes 10 ms after each start
            match p.on_crash(t) {
                Decision::Restart { at_ns } => {
                    delays.push((at_ns - t) / MS);
                    t = at_ns;
                    p.on_restarted(t);
                }
                Decision::GiveUp => break,
            }
        }
        assert_eq!(delays, vec![50, 100, 200, 400, 800]);
        assert_eq!(p.restarts(), 5);
        assert_eq!(p.consecutive_crashes(), 6);
    }

    #[test]
    fn a_stable_run_resets_the_back_off() {
        let mut p = RestartPolicy::new(RestartSettings::default(), 0);
        assert_eq!(p.on_crash(MS), Decision::Restart { at_ns: 51 * MS });
        p.on_restarted(51 * MS);
        assert_eq!(p.on_crash(52 * MS), Decision::Restart { at_ns: 152 * MS });
        p.on_restarted(152 * MS);
        // This instance ran a minute: the next crash is a first crash again.
        let later = 152 * MS + 60 * S;
        assert_eq!(
            p.on_crash(later),
            Decision::Restart {
                at_ns: later + 50 * MS
            }
        );
    }

    #[test]
    fn disabled_restarts_give_up_at_once() {
        let settings = RestartSettings {
            enabled: false,
            ..RestartSettings::default()
        };
        let mut p = RestartPolicy::new(settings, 0);
        assert_eq!(p.on_crash(S), Decision::GiveUp);
    }

    #[test]
    fn the_delay_is_capped() {
        let settings = RestartSettings {
            max_consecutive_crashes: 40,
            ..RestartSettings::default()
        };
        let mut p = RestartPolicy::new(settings, 0);
        let mut last = 0;
        for k in 0..40u64 {
            let t = k * 100 * S / 10_000;
            if let Decision::Restart { at_ns } = p.on_crash(t) {
                last = at_ns - t;
                p.on_restarted(at_ns);
            }
        }
        assert_eq!(last, 5_000 * MS);
    }
}
