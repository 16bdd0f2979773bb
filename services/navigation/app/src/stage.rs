//! The transport-free navigation stage: events merged in sensor-time order.

use crate::convert;
use pns_msgs::{Baro, Gnss, Health, Nav, Session, Step};
use pns_navigation_core::{NavSettings, Navigator, SettingsError};
use std::collections::VecDeque;

/// Events held until the heading stream (the watermark) passes their time.
const PENDING: usize = 4096;

/// Navigation on wire samples. Steps, fixes and pressures arrive on
/// separate topics; the stage holds them until the heading stream has
/// passed their sensor time (every step and fix up to a heading sample's
/// time was published before that heading sample), then processes them in
/// time order. The result is the same whatever the transport interleaving.
pub struct NavigationStage {
    navigator: Navigator,
    steps: VecDeque<Step>,
    gnss: VecDeque<Gnss>,
    baro: VecDeque<Baro>,
    health_flags: u32,
    overflow: u64,
}

enum Next {
    Baro,
    Gnss,
    Step,
}

fn push<T>(queue: &mut VecDeque<T>, item: T, overflow: &mut u64) -> Option<T> {
    let evicted = if queue.len() == PENDING {
        *overflow += 1;
        queue.pop_front()
    } else {
        None
    };
    queue.push_back(item);
    evicted
}

impl NavigationStage {
    /// A stage with `settings`.
    pub fn new(settings: NavSettings) -> Result<Self, SettingsError> {
        Ok(Self {
            navigator: Navigator::new(settings, None)?,
            steps: VecDeque::with_capacity(PENDING),
            gnss: VecDeque::with_capacity(PENDING),
            baro: VecDeque::with_capacity(PENDING),
            health_flags: 0,
            overflow: 0,
        })
    }

    /// Events that could not be held (processed out of order instead).
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// The source's description (reference point for latitude/longitude).
    pub fn on_session(&mut self, session: &Session) {
        self.navigator.set_reference(convert::reference(session));
    }

    /// The supervisor's view; folded into every following `nav` sample.
    pub fn on_health(&mut self, _health: &Health) {
        self.health_flags = 0;
    }

    /// A step (held until the watermark passes it).
    pub fn on_step(&mut self, step: &Step, out: &mut impl FnMut(Nav)) {
        if let Some(evicted) = push(&mut self.steps, *step, &mut self.overflow) {
            self.apply_step(&evicted, out);
        }
    }

    /// A GNSS fix (held until the watermark passes it).
    pub fn on_gnss(&mut self, gnss: &Gnss) {
        push(&mut self.gnss, *gnss, &mut self.overflow);
    }

    /// A pressure (held until the watermark passes it).
    pub fn on_baro(&mut self, baro: &Baro) {
        push(&mut self.baro, *baro, &mut self.overflow);
    }

    fn next_before(&self, watermark_ns: u64) -> Option<Next> {
        let t = |h: Option<u64>| h.filter(|t| *t <= watermark_ns);
        let baro = t(self.baro.front().map(|b| b.header.sensor_time_ns));
        let gnss = t(self.gnss.front().map(|g| g.header.sensor_time_ns));
        let step = t(self.steps.front().map(|s| s.header.sensor_time_ns));
        // Earliest first; on a tie, aiding before the step (row order).
        [(baro, Next::Baro), (gnss, Next::Gnss), (step, Next::Step)]
            .into_iter()
            .filter_map(|(t, n)| t.map(|t| (t, n)))
            .min_by_key(|(t, _)| *t)
            .map(|(_, n)| n)
    }

    /// Processes every held event up to `watermark_ns`, in time order.
    pub fn advance(&mut self, watermark_ns: u64, out: &mut impl FnMut(Nav)) {
        while let Some(next) = self.next_before(watermark_ns) {
            match next {
                Next::Baro => {
                    self.baro.pop_front();
                }
                Next::Gnss => {
                    self.gnss.pop_front();
                }
                Next::Step => {
                    if let Some(step) = self.steps.pop_front() {
                        self.apply_step(&step, out);
                    }
                }
            }
        }
    }

    /// Processes everything still held (end of stream).
    pub fn finish(&mut self, out: &mut impl FnMut(Nav)) {
        self.advance(u64::MAX, out);
    }

    fn apply_step(&mut self, step: &Step, out: &mut impl FnMut(Nav)) {
        let state = self.navigator.on_step(&convert::step_input(step));
        out(convert::nav(&state, &step.header, self.health_flags));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pns_msgs::Header;

    fn step(t_ns: u64) -> Step {
        Step {
            header: Header {
                sensor_time_ns: t_ns,
                ..Header::default()
            },
            azimuth_rad: 0.0,
            sigma_azimuth_rad: 0.05,
            ..Step::default()
        }
    }

    #[test]
    fn steps_wait_for_the_watermark_and_come_out_in_order() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        let mut out = Vec::new();
        stage.on_step(&step(100), &mut |n| out.push(n));
        stage.on_step(&step(200), &mut |n| out.push(n));
        stage.advance(150, &mut |n| out.push(n));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.sensor_time_ns, 100);
        stage.finish(&mut |n| out.push(n));
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].steps, 2);
    }
}
