//! Attitude from low-pass-filtered specific force (paper §1): walking
//! accelerations average out, gravity remains.

use nalgebra::Vector3;

/// First-order low-pass filter of a vector, driven by the sample interval so
/// that jittered or gappy timestamps keep the intended time constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass3 {
    tau_s: f64,
    state: Option<Vector3<f64>>,
}

impl LowPass3 {
    /// A filter with time constant `tau_s`.
    pub fn new(tau_s: f64) -> Self {
        Self { tau_s, state: None }
    }

    /// Feeds one sample `dt_s` after the previous; returns the filtered value.
    pub fn update(&mut self, x: Vector3<f64>, dt_s: f64) -> Vector3<f64> {
        let y = match self.state {
            None => x,
            Some(y) => {
                let alpha = dt_s / (self.tau_s + dt_s);
                y + (x - y) * alpha
            }
        };
        self.state = Some(y);
        y
    }

    /// The filtered value, once a sample arrived.
    pub fn value(&self) -> Option<Vector3<f64>> {
        self.state
    }

    /// Forgets the state.
    pub fn reset(&mut self) {
        self.state = None;
    }
}

/// Pitch and roll, rad (FRD: pitch positive nose up, roll positive right side down).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Attitude {
    /// Pitch θ, rad.
    pub pitch_rad: f64,
    /// Roll φ, rad.
    pub roll_rad: f64,
}

impl Attitude {
    /// Attitude of a unit whose specific force is `f` (FRD); at rest
    /// f = (g sinθ, −g cosθ sinφ, −g cosθ cosφ). None for a zero vector.
    pub fn from_specific_force(f: &Vector3<f64>) -> Option<Self> {
        let norm = f.norm();
        if !norm.is_finite() || norm < 1e-6 {
            return None;
        }
        Some(Self {
            pitch_rad: f.x.atan2(f.y.hypot(f.z)),
            roll_rad: (-f.y).atan2(-f.z),
        })
    }

    /// The unit "down" vector in the body frame.
    pub fn down(&self) -> Vector3<f64> {
        let (st, ct) = self.pitch_rad.sin_cos();
        let (sp, cp) = self.roll_rad.sin_cos();
        Vector3::new(-st, sp * ct, cp * ct)
    }

    /// Rate of the azimuth (clockwise from north) from body rates (Euler
    /// kinematics of the yaw-pitch-roll sequence).
    pub fn yaw_rate(&self, gyro_radps: &Vector3<f64>) -> f64 {
        let (sp, cp) = self.roll_rad.sin_cos();
        let ct = self.pitch_rad.cos().max(1e-3);
        (gyro_radps.y * sp + gyro_radps.z * cp) / ct
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn specific_force_at_rest(pitch: f64, roll: f64) -> Vector3<f64> {
        let g = 9.81;
        Vector3::new(
            g * pitch.sin(),
            -g * pitch.cos() * roll.sin(),
            -g * pitch.cos() * roll.cos(),
        )
    }

    #[test]
    fn level_unit_has_zero_attitude() {
        let a = Attitude::from_specific_force(&Vector3::new(0.0, 0.0, -9.81)).unwrap();
        assert_abs_diff_eq!(a.pitch_rad, 0.0);
        assert_abs_diff_eq!(a.roll_rad, 0.0);
    }

    #[test]
    fn pitch_up_is_positive_and_roll_right_is_positive() {
        let a = Attitude::from_specific_force(&specific_force_at_rest(0.2, -0.3)).unwrap();
        assert_abs_diff_eq!(a.pitch_rad, 0.2, epsilon = 1e-12);
        assert_abs_diff_eq!(a.roll_rad, -0.3, epsilon = 1e-12);
        assert_abs_diff_eq!(
            a.down(),
            -specific_force_at_rest(0.2, -0.3) / 9.81,
            epsilon = 1e-12
        );
    }

    #[test]
    fn zero_force_gives_no_attitude() {
        assert!(Attitude::from_specific_force(&Vector3::zeros()).is_none());
    }

    #[test]
    fn low_pass_settles_to_a_constant_input() {
        let mut lp = LowPass3::new(0.5);
        let x = Vector3::new(1.0, 2.0, 3.0);
        lp.update(Vector3::zeros(), 0.01);
        for _ in 0..1000 {
            lp.update(x, 0.01);
        }
        assert_abs_diff_eq!(lp.value().unwrap(), x, epsilon = 1e-6);
    }
}
