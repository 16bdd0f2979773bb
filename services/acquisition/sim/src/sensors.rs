//! Sensor error models: what a MEMS unit adds to the true quantities.

use crate::rng::{GaussMarkov, Rng};
use crate::settings::{
    AccelSettings, BaroSettings, GyroSettings, MagSettings, TemperatureSettings,
};
use nalgebra::{Matrix3, Vector3};

/// Gyroscope: ω_meas = (I + M)·ω + b(t) + n.
#[derive(Debug, Clone)]
pub(crate) struct Gyro {
    /// I + M (scale factors on the diagonal, cross-axis terms off it).
    pub(crate) gain: Matrix3<f64>,
    /// Turn-on bias, rad/s.
    pub(crate) turn_on_bias: Vector3<f64>,
    walk: [GaussMarkov; 3],
    walk_sigma: f64,
    temp_coeff: f64,
    noise_sigma: f64,
    noise: Rng,
}

impl Gyro {
    pub(crate) fn new(settings: &GyroSettings, rate_hz: f64, params: &mut Rng, noise: Rng) -> Self {
        let mut noise = noise;
        let sf = settings.scale_factor_std_pct / 100.0;
        let ca = settings.cross_axis_std_pct / 100.0;
        let gain = Matrix3::from_fn(|r, c| {
            if r == c {
                1.0 + sf * params.gauss()
            } else {
                ca * params.gauss()
            }
        });
        let sd_b = settings.turn_on_bias_std_dps.to_radians();
        let turn_on_bias = Vector3::new(params.gauss(), params.gauss(), params.gauss()) * sd_b;
        let dt = 1.0 / rate_hz;
        let walk = [
            GaussMarkov::new(&mut noise, settings.bias_tau_s, dt),
            GaussMarkov::new(&mut noise, settings.bias_tau_s, dt),
            GaussMarkov::new(&mut noise, settings.bias_tau_s, dt),
        ];
        Self {
            gain,
            turn_on_bias,
            walk,
            walk_sigma: settings.bias_instability_dps.to_radians(),
            temp_coeff: settings.temperature_coeff_dps_per_c.to_radians(),
            noise_sigma: settings.noise_density_dps_per_rthz.to_radians() * rate_hz.sqrt(),
            noise,
        }
    }

    /// Puts a drawn unit's turn-on bias (°/s) and scale-factor errors (%)
    /// in place of the ones drawn from the gyro settings; the cross-axis
    /// terms stay.
    pub(crate) fn set_unit(&mut self, turn_on_bias_dps: [f64; 3], scale_factor_pct: [f64; 3]) {
        self.turn_on_bias = Vector3::from(turn_on_bias_dps.map(f64::to_radians));
        self.gain
            .set_diagonal(&Vector3::from(scale_factor_pct.map(|k| 1.0 + k / 100.0)));
    }

    /// Bias now, at `delta_temp_c` from the start temperature, rad/s.
    pub(crate) fn bias(&self, delta_temp_c: f64) -> Vector3<f64> {
        let [x, y, z] = &self.walk;
        self.turn_on_bias
            + Vector3::new(x.value(), y.value(), z.value()) * self.walk_sigma
            + Vector3::repeat(self.temp_coeff * delta_temp_c)
    }

    /// One measurement of the true rate; advances the bias process.
    pub(crate) fn measure(
        &mut self,
        rate: &Vector3<f64>,
        delta_temp_c: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let bias = self.bias(delta_temp_c);
        let n = Vector3::new(self.noise.gauss(), self.noise.gauss(), self.noise.gauss())
            * self.noise_sigma;
        let out = self.gain * rate + bias + n;
        for w in &mut self.walk {
            w.step(&mut self.noise);
        }
        (out, bias)
    }
}

/// Accelerometer: f_meas = f + b + n.
#[derive(Debug, Clone)]
pub(crate) struct Accel {
    pub(crate) bias: Vector3<f64>,
    noise_sigma: f64,
    noise: Rng,
}

impl Accel {
    pub(crate) fn new(settings: &AccelSettings, params: &mut Rng, noise: Rng) -> Self {
        Self {
            bias: Vector3::new(params.gauss(), params.gauss(), params.gauss())
                * settings.bias_std_mps2,
            noise_sigma: settings.noise_mps2,
            noise,
        }
    }

    pub(crate) fn measure(&mut self, f: &Vector3<f64>) -> Vector3<f64> {
        let n = Vector3::new(self.noise.gauss(), self.noise.gauss(), self.noise.gauss());
        f + self.bias + n * self.noise_sigma
    }
}

/// Magnetometer: m_meas = S·Mᵀ·m_body + h + n.
#[derive(Debug, Clone)]
pub(crate) struct Magnetometer {
    pub(crate) soft_iron: Matrix3<f64>,
    /// Mᵀ: body axes to magnetometer axes.
    to_sensor: Matrix3<f64>,
    pub(crate) hard_iron: Vector3<f64>,
    noise_sigma: f64,
    noise: Rng,
}

impl Magnetometer {
    pub(crate) fn new(settings: &MagSettings, noise: Rng) -> Self {
        let [roll, pitch, yaw] = settings.misalignment_deg.map(f64::to_radians);
        let m = nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw);
        Self {
            soft_iron: Matrix3::from(settings.soft_iron).transpose(),
            to_sensor: m.transpose().into_inner(),
            hard_iron: Vector3::from(settings.hard_iron_ut),
            noise_sigma: settings.noise_ut,
            noise,
        }
    }

    pub(crate) fn measure(&mut self, body_ut: &Vector3<f64>) -> Vector3<f64> {
        let n = Vector3::new(self.noise.gauss(), self.noise.gauss(), self.noise.gauss());
        self.soft_iron * (self.to_sensor * body_ut) + self.hard_iron + n * self.noise_sigma
    }
}

/// Standard-atmosphere pressure at height `h_m`, Pa.
pub(crate) fn pressure_at(h_m: f64) -> f64 {
    101_325.0 * (1.0 - 2.255_77e-5 * h_m).max(0.0).powf(5.255_88)
}

/// Barometer: standard atmosphere + drift + noise.
#[derive(Debug, Clone)]
pub(crate) struct Barometer {
    noise_sigma: f64,
    drift_pa_per_s: f64,
    noise: Rng,
}

impl Barometer {
    pub(crate) fn new(settings: &BaroSettings, noise: Rng) -> Self {
        Self {
            noise_sigma: settings.noise_pa,
            drift_pa_per_s: settings.drift_pa_per_h / 3600.0,
            noise,
        }
    }

    pub(crate) fn measure(&mut self, t_s: f64, h_m: f64) -> f64 {
        pressure_at(h_m) + self.drift_pa_per_s * t_s + self.noise_sigma * self.noise.gauss()
    }
}

/// Sensor temperature.
#[derive(Debug, Clone)]
pub(crate) struct Thermometer {
    start_c: f64,
    warmup_c: f64,
    tau_s: f64,
    noise_sigma: f64,
    noise: Rng,
}

impl Thermometer {
    pub(crate) fn new(settings: &TemperatureSettings, noise: Rng) -> Self {
        Self {
            start_c: settings.start_c,
            warmup_c: settings.warmup_c,
            tau_s: settings.warmup_tau_s,
            noise_sigma: settings.noise_c,
            noise,
        }
    }

    /// True temperature change since the start, °C.
    pub(crate) fn delta(&self, t_s: f64) -> f64 {
        self.warmup_c * (1.0 - (-t_s / self.tau_s).exp())
    }

    /// Reading, °C.
    pub(crate) fn measure(&mut self, t_s: f64) -> f64 {
        self.start_c + self.delta(t_s) + self.noise_sigma * self.noise.gauss()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_falls_about_12_pa_per_metre_near_400_m() {
        let dp = pressure_at(400.0) - pressure_at(401.0);
        assert!(dp > 11.0 && dp < 12.5, "{dp}");
        assert!((pressure_at(0.0) - 101_325.0).abs() < 1e-9);
    }
}
