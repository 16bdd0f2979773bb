//! The step windows: sums over the samples between two confirmed peaks (or
//! a second without any), the windows held until the detector says which
//! peaks were steps, and the history of closed windows.

use super::HeadingEstimator;
use super::fusion::Anchors;
use super::propagation::{Motion, Sample};
use crate::StepOutput;
use crate::angles::CircularMean;
use crate::bias::BiasFilter;
use crate::steps::DetectedStep;
use nalgebra::Vector3;

/// What one step window (a step, or a second without steps) looked like.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepRecord {
    pub(super) t_ns: u64,
    /// Compass azimuth from the window's mean field and attitude, true north.
    pub(super) compass_rad: Option<f64>,
    /// Mean of the gyro integrated without updates (ψ): differences of it
    /// are rotations, free of the filter's update jumps.
    pub(super) pure_rad: f64,
    /// The bias filter at the end of the window, the compass fixes it
    /// rests on, and the raw yaw integral, time and samples so far: a
    /// disturbance found later restarts the bridge from here.
    pub(super) filter: BiasFilter,
    pub(super) anchors: Anchors,
    pub(super) raw_integral_rad: f64,
    pub(super) seconds_s: f64,
    pub(super) samples: u64,
}

/// Sums over the current step window.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Window {
    pub(super) start_ns: u64,
    pub(super) samples: u32,
    /// Sum of the tracked direction of gravity, and its samples.
    pub(super) down_sum: Vector3<f64>,
    pub(super) down_samples: u32,
    pub(super) b_sum: Vector3<f64>,
    pub(super) b_samples: u32,
    pub(super) gyro: CircularMean,
    pub(super) pure: CircularMean,
    pub(super) fused: CircularMean,
    /// The compass of every sample (true north) and the sum of its sigmas.
    pub(super) compass: CircularMean,
    pub(super) compass_sigma_sum_rad: f64,
    pub(super) raw_yaw_integral_rad: f64,
    pub(super) seconds_s: f64,
}

impl Window {
    /// The bias filter's frame moved by `delta_rad` (a new calibration):
    /// the filter's azimuths of the window move with it (its compass is
    /// the raw field's, read afresh when the window closes).
    pub(super) fn shift_azimuths(&mut self, delta_rad: f64) {
        self.gyro.rotate(delta_rad);
        self.fused.rotate(delta_rad);
    }

    /// Adds a later window to this one.
    pub(super) fn merge(&mut self, later: &Window) {
        if self.samples == 0 {
            self.start_ns = later.start_ns;
        }
        self.samples += later.samples;
        self.down_sum += later.down_sum;
        self.down_samples += later.down_samples;
        self.b_sum += later.b_sum;
        self.b_samples += later.b_samples;
        self.gyro.merge(&later.gyro);
        self.pure.merge(&later.pure);
        self.fused.merge(&later.fused);
        self.compass.merge(&later.compass);
        self.compass_sigma_sum_rad += later.compass_sigma_sum_rad;
        self.raw_yaw_integral_rad += later.raw_yaw_integral_rad;
        self.seconds_s += later.seconds_s;
    }
}

/// Places for the windows of held peaks: a bout's opening completes with
/// three at once, a fourth is margin (beyond, the oldest two are merged:
/// nothing is lost).
const HELD_WINDOWS: usize = 4;

/// Longest a peak's window is held, ns. An opening's first peak waits for
/// its third at most two of the longest step intervals of a bout and a
/// refractory interval (4.35 s by default); a step released after this
/// still comes out, with the window it is given out in.
const HELD_LONGEST_NS: u64 = 10_000_000_000;

/// The window of one confirmed peak not yet given out as a step.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct HeldWindow {
    /// Time of the peak that ended the window, ns.
    pub(super) peak_ns: u64,
    pub(super) window: Window,
    /// Angle turned at the window's end, rad.
    pub(super) turned_rad: f64,
}

/// The windows of confirmed peaks not yet given out as steps, oldest first.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct HeldWindows {
    windows: [Option<HeldWindow>; HELD_WINDOWS],
}

impl HeldWindows {
    pub(super) fn push(&mut self, peak_ns: u64, window: Window, turned_rad: f64) {
        if self.windows.iter().all(Option::is_some) {
            let [first, second, ..] = &mut self.windows;
            if let (Some(older), Some(newer)) = (first.take(), second.as_mut()) {
                let mut merged = older.window;
                merged.merge(&newer.window);
                newer.window = merged;
            }
            self.windows.rotate_left(1);
        }
        if let Some(slot) = self.windows.iter_mut().find(|w| w.is_none()) {
            *slot = Some(HeldWindow {
                peak_ns,
                window,
                turned_rad,
            });
        }
    }

    /// The held windows of peaks up to `peak_ns`, merged, with the angle
    /// turned at the end of the last; None if none.
    pub(super) fn take_until(&mut self, peak_ns: u64) -> Option<HeldWindow> {
        let mut merged: Option<HeldWindow> = None;
        while let Some(Some(held)) = self.windows.first()
            && held.peak_ns <= peak_ns
        {
            let held = self.windows.first_mut()?.take()?;
            self.windows.rotate_left(1);
            match &mut merged {
                Some(m) => {
                    m.window.merge(&held.window);
                    m.peak_ns = held.peak_ns;
                    m.turned_rad = held.turned_rad;
                }
                None => merged = Some(held),
            }
        }
        merged
    }

    /// Lets go of the windows of peaks up to `peak_ns` that were no steps:
    /// merged into the oldest window still held, or returned (merged) when
    /// none is, for the window that follows them.
    pub(super) fn release_until(&mut self, peak_ns: u64) -> Option<Window> {
        let mut rejected = self.take_until(peak_ns)?.window;
        match self.windows.first_mut() {
            Some(Some(next)) => {
                rejected.merge(&next.window);
                next.window = rejected;
                None
            }
            _ => Some(rejected),
        }
    }

    pub(super) fn is_empty(&self) -> bool {
        self.windows.iter().all(Option::is_none)
    }

    /// The filter's frame moved by `delta_rad`: so do the held windows'
    /// azimuths, or a bout's first steps, given out after a new
    /// calibration, would compare the filter with where it was before.
    pub(super) fn shift_azimuths(&mut self, delta_rad: f64) {
        for held in self.windows.iter_mut().flatten() {
            held.window.shift_azimuths(delta_rad);
        }
    }
}

/// Closed windows kept for the disturbance test, strides and restarts.
const HISTORY: usize = 8;

/// The last closed windows, a ring.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct History {
    records: [Option<StepRecord>; HISTORY],
    head: usize,
}

impl History {
    /// The window closed `k` windows ago (0: the last).
    pub(super) fn back(&self, k: usize) -> Option<StepRecord> {
        let index = (self.head + HISTORY - 1 - k % HISTORY) % HISTORY;
        self.records.get(index).copied().flatten()
    }

    pub(super) fn push(&mut self, record: StepRecord) {
        if let Some(slot) = self.records.get_mut(self.head) {
            *slot = Some(record);
        }
        self.head = (self.head + 1) % HISTORY;
    }

    /// Forgets every window (their compass or gyro no longer applies).
    pub(super) fn forget(&mut self) {
        self.records = [None; HISTORY];
    }

    /// A new calibration moved the compass frame by `delta_rad`: the
    /// recorded filters and compasses move with it, so that a bridge
    /// restarted from one of them is in the frame of the filter now.
    pub(super) fn shift_azimuths(&mut self, delta_rad: f64) {
        for record in self.records.iter_mut().flatten() {
            record.filter.shift_azimuth(delta_rad);
            record.compass_rad = record
                .compass_rad
                .map(|c| crate::angles::wrap_two_pi(c + delta_rad));
        }
    }
}

/// The current window, the held ones and the closed ones.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Windows {
    pub(super) current: Window,
    pub(super) held: HeldWindows,
    pub(super) history: History,
}

impl HeadingEstimator {
    /// Adds the sample to the current window; `b` is the iron-corrected field.
    pub(super) fn accumulate_window(&mut self, s: &Sample, motion: &Motion, b: &Vector3<f64>) {
        let w = &mut self.windows.current;
        if w.samples == 0 {
            w.start_ns = s.t_ns;
        }
        w.samples += 1;
        if s.acc_ok
            && let Some(d) = motion.down
        {
            w.down_sum += d;
            w.down_samples += 1;
        }
        if s.mag_ok {
            w.b_sum += b;
            w.b_samples += 1;
        }
        w.gyro.add(self.fusion.filter.azimuth());
        if let Some(reading) = self.compass.reading {
            w.compass.add(reading.azimuth_rad);
            w.compass_sigma_sum_rad += reading.sigma_rad;
        }
        w.pure.add(self.motion.pure_gyro_rad);
        w.raw_yaw_integral_rad += motion.yaw_rate_radps * s.dt_s;
        w.seconds_s += s.dt_s;
    }

    /// Windows follow the step detector: each confirmed peak ends one, and
    /// a step is given out with the window of its own peak (merged with
    /// those of the peaks before it that were not steps), even when the
    /// detector gives it out later (a bout's opening confirms three at
    /// once). Peaks let go without a step give their windows to what
    /// follows, and so do held windows older than any opening can be (the
    /// detector sees no samples while the accelerometer is invalid). A
    /// second without peaks closes a window too, so that the disturbance
    /// test and the bias updates go on.
    pub(super) fn on_detector(
        &mut self,
        t_ns: u64,
        step: Option<DetectedStep>,
        window_s: f64,
    ) -> Option<StepOutput> {
        if let Some(peak_ns) = self.steps.confirmed_peak_ns() {
            let window = core::mem::take(&mut self.windows.current);
            self.windows
                .held
                .push(peak_ns, window, self.turn.angle_rad());
        }
        if let Some(step) = step {
            let Some(own) = self.windows.held.take_until(step.t_ns) else {
                return self.close_window(t_ns, Some(step), self.turn.angle_rad());
            };
            let current = core::mem::replace(&mut self.windows.current, own.window);
            let output = self.close_window(t_ns, Some(step), own.turned_rad);
            self.windows.current = current;
            return output;
        }
        let resolved_ns = self
            .steps
            .complete_before_ns()
            .saturating_sub(1)
            .max(t_ns.saturating_sub(HELD_LONGEST_NS));
        if let Some(rejected) = self.windows.held.release_until(resolved_ns) {
            let later = core::mem::replace(&mut self.windows.current, rejected);
            self.windows.current.merge(&later);
        }
        if self.windows.held.is_empty() && window_s >= 1.0 {
            return self.close_window(t_ns, None, self.turn.angle_rad());
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window of `samples` samples from `start_ns`, each 0.01 s.
    fn window(start_ns: u64, samples: u32) -> Window {
        Window {
            start_ns,
            samples,
            seconds_s: 0.01 * f64::from(samples),
            ..Window::default()
        }
    }

    #[test]
    fn held_windows_move_with_the_filters_frame() {
        // A bout's opening holds its first windows until its third step; a
        // calibration learnt meanwhile moves the filter's frame by 30°: the
        // held windows' filter azimuths move with it, the pure gyro's not.
        let mut held = HeldWindows::default();
        let mut w = window(0, 2);
        for deg in [8.0f64, 12.0] {
            w.gyro.add(deg.to_radians());
            w.pure.add(deg.to_radians());
        }
        held.push(1_000_000_000, w, 0.0);
        held.shift_azimuths(30f64.to_radians());
        let taken = held.take_until(1_000_000_000).unwrap().window;
        let deg = |m: &crate::angles::CircularMean| m.mean().unwrap().to_degrees();
        assert!(
            (deg(&taken.gyro) - 40.0).abs() < 1e-9,
            "{}",
            deg(&taken.gyro)
        );
        assert!(
            (deg(&taken.pure) - 10.0).abs() < 1e-9,
            "{}",
            deg(&taken.pure)
        );
    }

    #[test]
    fn a_held_step_gets_its_own_window_and_a_rejected_peak_joins_the_next() {
        let mut held = HeldWindows::default();
        // A bout's opening: a push-off at 1.0 s, heel strikes at 1.5 and 2.0 s.
        held.push(1_000_000_000, window(0, 130), 0.0);
        held.push(1_500_000_000, window(1_300_000_000, 50), 0.1);
        held.push(2_000_000_000, window(1_800_000_000, 50), 0.2);
        // The push-off was not a step: the first step takes both windows.
        let first = held.take_until(1_500_000_000).unwrap();
        assert_eq!((first.window.start_ns, first.window.samples), (0, 180));
        assert!((first.window.seconds_s - 1.8).abs() < 1e-12);
        assert_eq!(first.turned_rad, 0.1);
        let second = held.take_until(2_000_000_000).unwrap().window;
        assert_eq!((second.start_ns, second.samples), (1_800_000_000, 50));
        assert!(held.is_empty());
        assert!(held.take_until(u64::MAX).is_none());
    }

    #[test]
    fn a_rejected_peak_joins_the_window_held_after_it() {
        let mut held = HeldWindows::default();
        held.push(1_000_000_000, window(0, 100), 0.0);
        held.push(1_500_000_000, window(1_000_000_000, 50), 0.0);
        // The first peak was let go: its window goes before the second's.
        assert!(held.release_until(1_000_000_000).is_none());
        let next = held.take_until(1_500_000_000).unwrap().window;
        assert_eq!((next.start_ns, next.samples), (0, 150));
        // With nothing held after it, the window is handed back.
        held.push(2_000_000_000, window(1_500_000_000, 50), 0.0);
        let back = held.release_until(2_000_000_000).unwrap();
        assert_eq!((back.start_ns, back.samples), (1_500_000_000, 50));
        assert!(held.is_empty());
    }

    #[test]
    fn more_held_windows_than_places_merge_and_lose_nothing() {
        let mut held = HeldWindows::default();
        for k in 0..5u32 {
            held.push(
                u64::from(k + 1) * 500_000_000,
                window(u64::from(k) * 500_000_000, 50),
                0.0,
            );
        }
        let all = held.take_until(u64::MAX).unwrap().window;
        assert_eq!((all.start_ns, all.samples), (0, 250));
    }
}
