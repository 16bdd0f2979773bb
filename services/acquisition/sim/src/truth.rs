//! What really happened: the truth the algorithms are scored against, and
//! its CSV files.

use crate::SimOutput;
use std::fmt;
use std::io::{self, Write};

/// What the walker is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Activity {
    /// Not moving (standstills, pauses).
    Standing,
    /// Turning on the spot with small steps in place.
    TurningOnSpot,
    /// Walking on level ground.
    Walking,
    /// Walking up or down stairs.
    Stairs,
}

impl Activity {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Activity::Standing => "standing",
            Activity::TurningOnSpot => "turning_on_spot",
            Activity::Walking => "walking",
            Activity::Stairs => "stairs",
        }
    }
}

impl fmt::Display for Activity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The true state of the unit at one IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Sample time, ns from the start.
    pub t_ns: u64,
    /// Position of the unit, east of the start, m (includes the gait
    /// oscillation of the waist around the mean path).
    pub east_m: f64,
    /// North of the start, m.
    pub north_m: f64,
    /// Up from the start, m.
    pub up_m: f64,
    /// Walking direction (of the walker's path frame), degrees clockwise
    /// from true north, [0, 360).
    pub heading_deg: f64,
    /// Azimuth of the unit's x axis, degrees from true north, [0, 360)
    /// (walking direction + misalignment + hip sway).
    pub yaw_deg: f64,
    /// Pitch of the unit, degrees (nose up positive).
    pub pitch_deg: f64,
    /// Roll of the unit, degrees (right side down positive).
    pub roll_deg: f64,
    /// What the walker is doing.
    pub activity: Activity,
    /// The GNSS receiver has a fix now (sky in view and re-acquired).
    pub gnss_available: bool,
    /// Norm of the non-Earth field (environment dipoles) at the unit, µT.
    pub disturbance_ut: f64,
    /// Gyro bias now (turn-on + Gauss–Markov + temperature), body axes, rad/s.
    pub gyro_bias_radps: [f64; 3],
}

/// One true heel strike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthStep {
    /// 0 for the first step of the run; `true_steps()[i].index == i`.
    pub index: u64,
    /// Heel strike time, ns from the start.
    pub t_ns: u64,
    /// Position of the waist on the mean path at the heel strike (without
    /// the centimetre gait oscillation), east, m.
    pub east_m: f64,
    /// North, m.
    pub north_m: f64,
    /// Up, m.
    pub up_m: f64,
    /// Horizontal distance walked since the previous heel strike, m (0 for
    /// steps in place). Consecutive positions along a straight differ by it.
    pub length_m: f64,
    /// A step in place (turning on the spot).
    pub in_place: bool,
}

/// Header of truth.csv.
pub const TRUTH_HEADER: &str = "t_s,east_m,north_m,up_m,heading_deg";
/// Header of truth-steps.csv.
pub const STEPS_HEADER: &str = "t_s,index,east_m,north_m,up_m,length_m,in_place";

/// Nanoseconds as exact decimal seconds (trailing zeros trimmed, at least
/// one decimal).
fn seconds(t_ns: u64) -> String {
    let mut text = format!("{}.{:09}", t_ns / 1_000_000_000, t_ns % 1_000_000_000);
    while text.ends_with('0') && !text.ends_with(".0") {
        text.pop();
    }
    text
}

/// Writes truth.csv (decimated) and truth-steps.csv (every true step) from
/// the simulator's outputs. Positions and lengths are printed with 4
/// decimals (0.1 mm), headings with 4 decimals (0.0001°), times as exact
/// decimal seconds.
pub struct TruthWriter<W: Write> {
    truth: W,
    steps: W,
    period_ns: u64,
    next_row_ns: u64,
    headers_written: bool,
}

impl<W: Write> TruthWriter<W> {
    /// A writer with truth rows at 10 Hz (the default `truth_rate_hz`).
    pub fn new(truth: W, steps: W) -> Self {
        Self::with_period_ns(truth, steps, 100_000_000)
    }

    /// A writer with one truth row per `period_ns` (see
    /// [`crate::Simulator::truth_period_ns`]); the first sample at or after
    /// each multiple gets a row.
    pub fn with_period_ns(truth: W, steps: W, period_ns: u64) -> Self {
        Self {
            truth,
            steps,
            period_ns: period_ns.max(1),
            next_row_ns: 0,
            headers_written: false,
        }
    }

    fn headers(&mut self) -> io::Result<()> {
        if !self.headers_written {
            writeln!(self.truth, "{TRUTH_HEADER}")?;
            writeln!(self.steps, "{STEPS_HEADER}")?;
            self.headers_written = true;
        }
        Ok(())
    }

    /// Adds one sample: a truth row when one is due, a step row when the
    /// sample carries a heel strike.
    pub fn push(&mut self, out: &SimOutput) -> io::Result<()> {
        self.headers()?;
        let t = &out.truth;
        if t.t_ns >= self.next_row_ns {
            writeln!(
                self.truth,
                "{},{:.4},{:.4},{:.4},{:.4}",
                seconds(t.t_ns),
                t.east_m,
                t.north_m,
                t.up_m,
                t.heading_deg
            )?;
            while self.next_row_ns <= t.t_ns {
                self.next_row_ns = self.next_row_ns.saturating_add(self.period_ns);
            }
        }
        if let Some(s) = &out.step {
            writeln!(
                self.steps,
                "{},{},{:.4},{:.4},{:.4},{:.4},{}",
                seconds(s.t_ns),
                s.index,
                s.east_m,
                s.north_m,
                s.up_m,
                s.length_m,
                s.in_place
            )?;
        }
        Ok(())
    }

    /// Writes the headers if nothing was pushed, and flushes both files.
    pub fn finish(mut self) -> io::Result<()> {
        self.headers()?;
        self.truth.flush()?;
        self.steps.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_are_exact() {
        assert_eq!(seconds(0), "0.0");
        assert_eq!(seconds(10_000_000), "0.01");
        assert_eq!(seconds(1_234_567_891), "1.234567891");
        assert_eq!(seconds(5_000_000_000), "5.0");
    }
}
