//! Turns: how far the unit has rotated in the current turn, and the
//! horizontal field collected meanwhile for a calibration fit.

use crate::compass::Horizontal;

/// Time constant of the yaw rate that decides whether the unit turns, s.
const RATE_TAU_S: f64 = 1.0;

/// Samples kept for a calibration fit: 60 s at 100 Hz.
const CALIBRATION_CAPACITY: usize = 6000;

/// Tracks one rotation at a time.
#[derive(Debug, Clone)]
pub struct TurnTracker {
    rate: Option<f64>,
    angle_rad: f64,
    quiet_s: f64,
    points: Vec<Horizontal>,
}

impl TurnTracker {
    /// An idle tracker with its sample buffer allocated.
    pub fn new() -> Self {
        Self {
            rate: None,
            angle_rad: 0.0,
            quiet_s: 0.0,
            points: Vec::with_capacity(CALIBRATION_CAPACITY),
        }
    }

    /// Rotation of the current turn so far, rad (signed).
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// The raw horizontal field collected over the current turn.
    pub fn points(&self) -> &[Horizontal] {
        &self.points
    }

    /// Feeds the yaw rate and the raw horizontal field; true when a turn
    /// just ended (rate below the threshold for a second).
    pub fn update(
        &mut self,
        yaw_rate: f64,
        dt_s: f64,
        h: Horizontal,
        turn_rate_radps: f64,
    ) -> bool {
        // Over a stride, so that hip sway (±4° at ~0.9 Hz, tens of °/s) is
        // not a turn.
        let alpha = dt_s / (RATE_TAU_S + dt_s);
        let rate = match self.rate {
            None => yaw_rate,
            Some(r) => r + (yaw_rate - r) * alpha,
        };
        self.rate = Some(rate);
        let turning = rate.abs() > turn_rate_radps;
        if turning {
            self.angle_rad += yaw_rate * dt_s;
            self.quiet_s = 0.0;
        } else if self.angle_rad != 0.0 {
            self.quiet_s += dt_s;
            if self.quiet_s > 1.0 {
                return true;
            }
        }
        if (turning || self.angle_rad != 0.0) && self.points.len() < self.points.capacity() {
            self.points.push(h);
        }
        false
    }

    /// Forgets the current turn (keeps the buffer).
    pub fn reset(&mut self) {
        self.angle_rad = 0.0;
        self.quiet_s = 0.0;
        self.points.clear();
    }
}

/// Steps in a row, each less than 30° into a turn, that make the first
/// walking reference.
const FIRST_REFERENCE_STEPS: usize = 4;

/// A step this far into a turn is not taken outside it, rad (30°).
const OUTSIDE_TURN_RAD: f64 = 30.0 * core::f64::consts::PI / 180.0;

/// The heel-strike peak of walking, the reference a step on the spot is
/// judged against: an exponential mean (1/10 per step) over steps outside
/// turns. The first reference is the mean of a few such steps in a row: a
/// walk often begins with the calibration turn, whose first steps, taken
/// before the turn has grown, are no walking steps.
#[derive(Debug, Clone, Copy, Default)]
pub struct WalkingPeak {
    mean_mps2: Option<f64>,
    first: [f64; FIRST_REFERENCE_STEPS],
    in_row: usize,
}

impl WalkingPeak {
    /// The walking peak, m/s² (None before the first reference).
    pub fn get(&self) -> Option<f64> {
        self.mean_mps2
    }

    /// A step with heel-strike peak `peak_mps2`, taken `turned_rad` into
    /// the current turn.
    pub fn on_step(&mut self, peak_mps2: f64, turned_rad: f64) {
        let outside = turned_rad.abs() < OUTSIDE_TURN_RAD;
        match self.mean_mps2 {
            Some(w) if outside => self.mean_mps2 = Some(0.9 * w + 0.1 * peak_mps2),
            Some(_) => {}
            None if outside => {
                if let Some(slot) = self.first.get_mut(self.in_row) {
                    *slot = peak_mps2;
                    self.in_row += 1;
                }
                if self.in_row == FIRST_REFERENCE_STEPS {
                    self.mean_mps2 =
                        Some(self.first.iter().sum::<f64>() / FIRST_REFERENCE_STEPS as f64);
                }
            }
            None => self.in_row = 0,
        }
    }
}

impl Default for TurnTracker {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_calibration_turn_at_the_start_does_not_become_the_walking_reference() {
        let mut w = WalkingPeak::default();
        // The turn's first two steps, before it has grown to 30°: low peaks.
        w.on_step(1.0, 0.0);
        w.on_step(1.1, 0.4);
        // Further into it, then walking.
        for turned in [1.0, 1.5, 2.0] {
            w.on_step(1.0, turned);
            assert_eq!(w.get(), None);
        }
        for peak in [3.0, 3.4, 3.6] {
            w.on_step(peak, 0.0);
            assert_eq!(w.get(), None);
        }
        w.on_step(4.0, 0.0);
        assert_eq!(w.get(), Some(3.5));
        // Then it follows walking steps, and ignores those in turns.
        w.on_step(1.0, 1.0);
        assert_eq!(w.get(), Some(3.5));
        w.on_step(4.5, 0.1);
        assert!((w.get().unwrap() - 3.6).abs() < 1e-12);
    }
}
