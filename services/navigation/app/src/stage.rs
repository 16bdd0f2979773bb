//! The transport-free navigation stage: events merged in sensor-time order,
//! the supervisor's health folded into every solution.

use crate::convert;
use pns_msgs::{
    Baro, Gnss, Health, Nav, Session, Step, aiding_status, health_flags, health_state, process,
};
use pns_navigation_core::{NavSettings, Navigator, SettingsError, Trust};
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
    supervisor_flags: u32,
    /// Everything the supervisor reported since the last solution: a
    /// process that died and came back between two steps still marks the
    /// next one.
    since_last_step_flags: u32,
    unsupervised: bool,
    timing_matters: bool,
    last_step_seq: Option<u64>,
    upstream_lost: u64,
    gap_pending: bool,
    gap_until_ns: Option<u64>,
    input_gap_hold_ns: u64,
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

/// Health bits for the supervisor's view of the processes. `timing_matters`:
/// the delivery is live, so a late or stalled process loses samples; in
/// lossless delivery it only delays them.
pub fn fold_health(health: &Health, timing_matters: bool) -> u32 {
    let degraded = |p: u32| {
        health.states.get(p as usize).is_some_and(|s| match *s {
            health_state::DEAD | health_state::RESTARTED | health_state::FAILED => true,
            health_state::LATE | health_state::STALLED => timing_matters,
            _ => false,
        })
    };
    [
        (process::ACQUISITION, health_flags::ACQUISITION_DEGRADED),
        (process::HEADING, health_flags::HEADING_DEGRADED),
        (process::NAVIGATION, health_flags::NAVIGATION_DEGRADED),
    ]
    .iter()
    .filter(|(p, _)| degraded(*p))
    .fold(0, |bits, (_, bit)| bits | bit)
}

impl NavigationStage {
    /// A stage with `settings`.
    pub fn new(settings: NavSettings) -> Result<Self, SettingsError> {
        Ok(Self {
            navigator: Navigator::new(settings, None)?,
            steps: VecDeque::with_capacity(PENDING),
            gnss: VecDeque::with_capacity(PENDING),
            baro: VecDeque::with_capacity(PENDING),
            supervisor_flags: 0,
            since_last_step_flags: 0,
            unsupervised: false,
            timing_matters: false,
            last_step_seq: None,
            upstream_lost: 0,
            gap_pending: false,
            gap_until_ns: None,
            input_gap_hold_ns: (settings.input_gap_hold_s * 1e9) as u64,
            overflow: 0,
        })
    }

    /// Events that could not be held (processed out of order instead).
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// The core navigator (for telemetry and tests).
    pub fn navigator(&self) -> &Navigator {
        &self.navigator
    }

    /// Live delivery: a late or stalled process loses samples, so it
    /// lowers the reliability (default: lossless, where it only delays them).
    pub fn set_live_delivery(&mut self, live: bool) {
        self.timing_matters = live;
    }

    /// Carries on from a predecessor's last solution (a restart).
    pub fn resume(&mut self, r: &pns_navigation_core::NavResume) {
        self.navigator.resume(r);
    }

    /// The source's description (reference point for latitude/longitude).
    pub fn on_session(&mut self, session: &Session) {
        self.navigator.set_reference(convert::reference(session));
    }

    /// The supervisor's view; folded into every following `nav` sample.
    pub fn on_health(&mut self, health: &Health) {
        self.supervisor_flags = fold_health(health, self.timing_matters);
        self.since_last_step_flags |= self.supervisor_flags;
        self.unsupervised = false;
    }

    /// No `health` sample arrived for too long (the app's clock says so).
    pub fn on_supervisor_silent(&mut self) {
        self.unsupervised = true;
    }

    /// Total input samples lost upstream so far (sequence gaps the
    /// transport counted); an increase marks an input gap.
    pub fn on_inputs_lost(&mut self, total: u64) {
        if total > self.upstream_lost {
            self.gap_pending = true;
        }
        self.upstream_lost = self.upstream_lost.max(total);
    }

    /// The `health_flags` the next solution will carry, at sensor time `t_ns`.
    pub fn health_flags(&self, t_ns: u64) -> u32 {
        let mut bits = self.supervisor_flags | self.since_last_step_flags;
        if self.unsupervised {
            bits |= health_flags::UNSUPERVISED;
        }
        if self.gap_until_ns.is_some_and(|until| t_ns <= until) {
            bits |= health_flags::INPUT_GAP;
        }
        bits
    }

    /// A step (held until the watermark passes it).
    pub fn on_step(&mut self, step: &Step, out: &mut impl FnMut(Nav)) {
        if let Some(evicted) = push(&mut self.steps, *step, &mut self.overflow) {
            self.apply_step(&evicted, out);
        }
    }

    /// A GNSS fix (held until the watermark passes it).
    pub fn on_gnss(&mut self, gnss: &Gnss) {
        if let Some(evicted) = push(&mut self.gnss, *gnss, &mut self.overflow) {
            self.navigator.on_gnss(&convert::gnss_input(&evicted));
        }
    }

    /// A pressure (held until the watermark passes it).
    pub fn on_baro(&mut self, baro: &Baro) {
        if let Some(evicted) = push(&mut self.baro, *baro, &mut self.overflow) {
            self.apply_baro(&evicted);
        }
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
                    if let Some(b) = self.baro.pop_front() {
                        self.apply_baro(&b);
                    }
                }
                Next::Gnss => {
                    if let Some(g) = self.gnss.pop_front() {
                        self.navigator.on_gnss(&convert::gnss_input(&g));
                    }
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

    fn apply_baro(&mut self, b: &Baro) {
        self.navigator.on_baro(
            b.header.sensor_time_ns,
            b.pressure_pa,
            b.status & aiding_status::INVALID != 0,
        );
    }

    fn apply_step(&mut self, step: &Step, out: &mut impl FnMut(Nav)) {
        let t = step.header.sensor_time_ns;
        // A step sequence number that jumps means steps were lost on the
        // way; one that starts again means heading fusion restarted, and
        // lost the steps of its downtime.
        let seq = step.header.seq;
        if self
            .last_step_seq
            .is_some_and(|last| seq > last + 1 || seq < last)
        {
            self.gap_pending = true;
        }
        self.last_step_seq = Some(seq);
        if self.gap_pending {
            self.gap_pending = false;
            self.gap_until_ns = Some(t.saturating_add(self.input_gap_hold_ns));
        }
        let bits = self.health_flags(t);
        self.since_last_step_flags = 0;
        let degraded = health_flags::ACQUISITION_DEGRADED
            | health_flags::HEADING_DEGRADED
            | health_flags::NAVIGATION_DEGRADED
            | health_flags::INPUT_GAP;
        let trust = Trust {
            heading: bits & degraded == 0,
            baro: bits & (health_flags::ACQUISITION_DEGRADED | health_flags::INPUT_GAP) == 0,
        };
        let state = self.navigator.on_step(&convert::step_input(step), trust);
        out(convert::nav(&state, &step.header, bits));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pns_msgs::{Header, nav_flags};

    fn step(t_ns: u64, seq: u64) -> Step {
        Step {
            header: Header {
                seq,
                sensor_time_ns: t_ns,
                ..Header::default()
            },
            duration_s: 0.5,
            azimuth_rad: 0.0,
            sigma_azimuth_rad: 0.05,
            mode: pns_msgs::heading_mode::COMPASS,
            since_bias_update_s: 1.0,
            ..Step::default()
        }
    }

    fn health(heading: u32) -> Health {
        let mut h = Health {
            states: [health_state::OK; process::COUNT],
            ..Health::default()
        };
        h.states[process::HEADING as usize] = heading;
        h
    }

    #[test]
    fn steps_wait_for_the_watermark_and_come_out_in_order() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        let mut out = Vec::new();
        stage.on_step(&step(100, 0), &mut |n| out.push(n));
        stage.on_step(&step(200, 1), &mut |n| out.push(n));
        stage.advance(150, &mut |n| out.push(n));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.sensor_time_ns, 100);
        stage.finish(&mut |n| out.push(n));
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].steps, 2);
    }

    fn one(stage: &mut NavigationStage, t_ns: u64, seq: u64) -> Nav {
        let mut out = Vec::new();
        stage.on_step(&step(t_ns, seq), &mut |n| out.push(n));
        stage.finish(&mut |n| out.push(n));
        out.pop().unwrap()
    }

    #[test]
    fn a_dead_heading_is_flagged_and_lowers_the_reliability_until_it_is_back() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        stage.on_health(&health(health_state::OK));
        let ok = one(&mut stage, 1_000_000_000, 0);
        assert_eq!(ok.health_flags, 0);
        assert_eq!(ok.redundancy_pct, 75.0);
        stage.on_health(&health(health_state::DEAD));
        let dead = one(&mut stage, 1_500_000_000, 1);
        assert_eq!(dead.health_flags, health_flags::HEADING_DEGRADED);
        assert_eq!(dead.redundancy_pct, 0.0);
        assert_eq!(dead.reliability_plan_pct, 0.0);
        assert!(dead.flags & nav_flags::UNTRUSTED != 0);
        stage.on_health(&health(health_state::RESTARTED));
        let restarted = one(&mut stage, 2_000_000_000, 2);
        assert_eq!(restarted.health_flags, health_flags::HEADING_DEGRADED);
        stage.on_health(&health(health_state::OK));
        let back = one(&mut stage, 2_500_000_000, 3);
        assert_eq!(back.health_flags, 0);
        assert_eq!(back.redundancy_pct, 75.0);
    }

    #[test]
    fn a_death_between_two_steps_marks_the_next_one() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        stage.on_health(&health(health_state::OK));
        assert_eq!(one(&mut stage, 500_000_000, 0).health_flags, 0);
        assert_eq!(one(&mut stage, 1_000_000_000, 1).health_flags, 0);
        stage.on_health(&health(health_state::DEAD));
        stage.on_health(&health(health_state::OK));
        // The restarted heading numbers its steps from 0 again: a gap.
        let next = one(&mut stage, 1_500_000_000, 0);
        assert_eq!(
            next.health_flags,
            health_flags::HEADING_DEGRADED | health_flags::INPUT_GAP
        );
        assert_eq!(one(&mut stage, 60_000_000_000, 1).health_flags, 0);
    }

    #[test]
    fn late_and_stalled_count_only_in_live_delivery() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        stage.on_health(&health(health_state::STALLED));
        assert_eq!(one(&mut stage, 1_000_000_000, 0).health_flags, 0);
        stage.set_live_delivery(true);
        stage.on_health(&health(health_state::LATE));
        assert_eq!(
            one(&mut stage, 1_500_000_000, 1).health_flags,
            health_flags::HEADING_DEGRADED
        );
        stage.on_supervisor_silent();
        let n = one(&mut stage, 2_000_000_000, 2);
        assert!(n.health_flags & health_flags::UNSUPERVISED != 0);
    }

    #[test]
    fn a_gap_in_the_step_sequence_is_an_input_gap_for_a_while() {
        let mut stage = NavigationStage::new(NavSettings::default()).unwrap();
        assert_eq!(one(&mut stage, 1_000_000_000, 0).health_flags, 0);
        let after_gap = one(&mut stage, 1_500_000_000, 5);
        assert_eq!(after_gap.health_flags, health_flags::INPUT_GAP);
        assert_eq!(after_gap.reliability_plan_pct, 0.0);
        assert_eq!(
            one(&mut stage, 4_000_000_000, 6).health_flags,
            health_flags::INPUT_GAP
        );
        assert_eq!(one(&mut stage, 7_000_000_000, 7).health_flags, 0);
        stage.on_inputs_lost(3);
        assert_eq!(
            one(&mut stage, 7_500_000_000, 8).health_flags,
            health_flags::INPUT_GAP
        );
    }
}
