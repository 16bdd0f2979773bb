//! Independent, reproducible random streams: one PCG generator per
//! subsystem, seeded through SplitMix64 from the run seed, so adding draws
//! to one subsystem never shifts the numbers of another.

use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

/// Which subsystem a stream feeds.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    /// Leg speeds, step durations and lengths.
    Route = 1,
    /// Per-step acceleration amplitudes.
    GaitAmplitude,
    /// Phases of the standing sway.
    Posture,
    /// Gyro turn-on bias, scale factors, cross-axis terms.
    GyroParams,
    /// Gyro white noise and bias random walk.
    GyroNoise,
    /// Accelerometer bias.
    AccelParams,
    /// Accelerometer white noise.
    AccelNoise,
    /// Magnetometer white noise.
    MagNoise,
    /// Barometer noise.
    Baro,
    /// GNSS errors.
    Gnss,
    /// Temperature noise.
    Temperature,
    /// Dipole layout (seeded by the environment seed, not the run seed).
    Environment,
    /// The sensor unit drawn per seed (`variation`).
    Unit,
    /// The walker drawn per seed.
    Walker,
    /// The GNSS receiver drawn per seed.
    Receiver,
    /// GNSS multipath bursts.
    Multipath,
}

/// One SplitMix64 step.
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of one subsystem for one seed.
pub(crate) fn stream(seed: u64, which: Stream) -> Rng {
    let mut state = seed ^ (which as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    let a = u128::from(splitmix64(&mut state));
    let b = u128::from(splitmix64(&mut state));
    let c = u128::from(splitmix64(&mut state));
    let d = u128::from(splitmix64(&mut state));
    Rng(Pcg64::new((a << 64) | b, (c << 64) | d))
}

/// A seeded generator with the two draws the simulator needs.
#[derive(Debug, Clone)]
pub(crate) struct Rng(Pcg64);

impl Rng {
    /// Standard normal draw.
    pub(crate) fn gauss(&mut self) -> f64 {
        self.0.sample(StandardNormal)
    }

    /// Uniform draw in [lo, hi).
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u: f64 = self.0.random();
        lo + (hi - lo) * u
    }
}

/// A first-order Gauss–Markov process with unit stationary variance,
/// stepped at a fixed interval.
#[derive(Debug, Clone)]
pub(crate) struct GaussMarkov {
    state: f64,
    rho: f64,
    drive: f64,
}

impl GaussMarkov {
    /// Starts in the stationary distribution.
    pub(crate) fn new(rng: &mut Rng, tau_s: f64, dt_s: f64) -> Self {
        let rho = (-dt_s / tau_s).exp();
        Self {
            state: rng.gauss(),
            rho,
            drive: (1.0 - rho * rho).max(0.0).sqrt(),
        }
    }

    /// Current value (unit variance).
    pub(crate) fn value(&self) -> f64 {
        self.state
    }

    /// Advances one interval.
    pub(crate) fn step(&mut self, rng: &mut Rng) {
        self.state = self.rho * self.state + self.drive * rng.gauss();
    }
}
