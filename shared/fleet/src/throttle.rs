//! A rate limit for a thin radio link: at most one sample per interval,
//! and always the newest. A sample that comes before the interval is up
//! waits, replaced by any newer one, and goes out when it is up, so the
//! last state of a walk is sent, and after a link fault the next send is
//! the newest state, never a backlog.

/// The newest sample, held back until it may go.
#[derive(Debug, Clone)]
pub struct Throttle<T> {
    interval_ns: u64,
    last_sent_ns: Option<u64>,
    pending: Option<T>,
}

impl<T> Throttle<T> {
    /// At most one sample per `interval_ns` (0: every sample).
    pub fn new(interval_ns: u64) -> Self {
        Self {
            interval_ns,
            last_sent_ns: None,
            pending: None,
        }
    }

    /// At most `rate_hz` samples a second (0 or less, or not finite: every
    /// sample).
    pub fn per_second(rate_hz: f64) -> Self {
        let interval_ns = if rate_hz.is_finite() && rate_hz > 0.0 {
            // Saturates for absurdly low rates.
            (1e9 / rate_hz) as u64
        } else {
            0
        };
        Self::new(interval_ns)
    }

    /// A new sample: it replaces one still waiting.
    pub fn offer(&mut self, sample: T) {
        self.pending = Some(sample);
    }

    /// The sample to send at `now_ns`, if one waits and its interval is up.
    pub fn take_due(&mut self, now_ns: u64) -> Option<T> {
        let due = self
            .last_sent_ns
            .is_none_or(|sent| now_ns.saturating_sub(sent) >= self.interval_ns);
        if !due {
            return None;
        }
        let sample = self.pending.take()?;
        self.last_sent_ns = Some(now_ns);
        Some(sample)
    }

    /// When the waiting sample may go, ns; None when nothing waits.
    pub fn due_at(&self) -> Option<u64> {
        self.pending.as_ref()?;
        Some(
            self.last_sent_ns
                .map_or(0, |sent| sent.saturating_add(self.interval_ns)),
        )
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn at_most_one_per_interval_and_always_the_newest() {
        let mut t = Throttle::per_second(1.0);
        assert_eq!(t.take_due(0), None);
        t.offer(1);
        assert_eq!(t.take_due(0), Some(1));
        // Three more within the second: only the newest goes, when it is up.
        for (k, at) in [(2, S / 4), (3, S / 2), (4, 3 * S / 4)] {
            t.offer(k);
            assert_eq!(t.take_due(at), None);
        }
        assert_eq!(t.due_at(), Some(S));
        assert_eq!(t.take_due(S), Some(4));
        assert_eq!(t.take_due(2 * S), None);
        // After a long silence (a link fault), the next one goes at once.
        t.offer(5);
        assert_eq!(t.take_due(60 * S), Some(5));
    }

    #[test]
    fn no_rate_is_every_sample() {
        let mut t = Throttle::per_second(0.0);
        for k in 0..5 {
            t.offer(k);
            assert_eq!(t.take_due(7), Some(k));
        }
        assert_eq!(Throttle::<u8>::per_second(f64::NAN).interval_ns, 0);
    }
}
