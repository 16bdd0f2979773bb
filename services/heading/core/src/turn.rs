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

impl Default for TurnTracker {
    fn default() -> Self {
        Self::new()
    }
}
