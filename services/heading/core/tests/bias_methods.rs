//! The three bias methods against a known injected bias, over many seeds:
//! each converges to it, and the sigma it reports matches the error it
//! actually makes (the paper's error propagation, checked by Monte Carlo).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns_heading_core::bias::{AzimuthFix, BiasFilter, BiasMethod, BiasSettings, Considered};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

const RATE_HZ: f64 = 100.0;
const STEP_S: f64 = 0.55;
const COMPASS_SIGMA_DEG: f64 = 3.0;

struct Run {
    bias_error_dps: f64,
    bias_sigma_dps: f64,
    azimuth_error_deg: Vec<f64>,
    azimuth_sigma_deg: Vec<f64>,
}

/// A walk of `seconds` on a slowly meandering path; the compass has white
/// noise of 3°. The gyro follows each method's own model: for the
/// unweighted and exponential filters a constant bias and white rate noise
/// (3.2); for the Kalman filter (3.20): a driving noise w of the configured
/// spectral density on the rate, and the bias as a first-order Markov
/// process driven by the same noise scaled by a — with the sign that makes
/// (1, a) the error-state gain of (3.20) in the filter's convention
/// (φ* = ∫(ω − b)): the bias moves by −a·w when the rate moves by +w.
fn run(method: BiasMethod, seed: u64, seconds: f64) -> Run {
    // The prior matches how the true bias is drawn (uniform ±0.5 °/s, σ
    // 0.29 °/s): a sigma can only be honest about what it was told.
    let settings = BiasSettings {
        method,
        initial_bias_sigma_dps: 0.5 / 3f64.sqrt(),
        ..BiasSettings::default()
    };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut true_bias = rng.random_range(-0.5f64..0.5).to_radians();
    let rate_noise = Normal::new(0.0, settings.gyro_noise_dps.to_radians()).unwrap();
    let dt_model = 1.0 / RATE_HZ;
    let driving = Normal::new(
        0.0,
        (settings
            .kalman_driving_noise_deg2ps
            .to_radians()
            .to_radians()
            / dt_model)
            .sqrt(),
    )
    .unwrap();
    let beta = 1.0 / settings.kalman_correlation_time_s;
    let kalman = method == BiasMethod::Kalman;
    let compass_noise = Normal::new(0.0, COMPASS_SIGMA_DEG.to_radians()).unwrap();
    let mut f = BiasFilter::new(settings);
    let mut truth = 0.3f64;
    f.align(AzimuthFix {
        azimuth_rad: truth + compass_noise.sample(&mut rng),
        sigma_rad: COMPASS_SIGMA_DEG.to_radians(),
        t_ns: 0,
    });
    let dt = 1.0 / RATE_HZ;
    let per_step = (STEP_S * RATE_HZ) as u64;
    let steps = (seconds / STEP_S) as u64;
    let mut out = Run {
        bias_error_dps: 0.0,
        bias_sigma_dps: 0.0,
        azimuth_error_deg: Vec::new(),
        azimuth_sigma_deg: Vec::new(),
    };
    for k in 1..=steps {
        let turn_rate = 0.05 * ((k as f64) * 0.01).sin();
        for _ in 0..per_step {
            truth += turn_rate * dt;
            let w = if kalman {
                driving.sample(&mut rng)
            } else {
                0.0
            };
            if kalman {
                true_bias += (-beta * true_bias - settings.kalman_a * w) * dt;
            }
            f.propagate(turn_rate + true_bias + w + rate_noise.sample(&mut rng), dt);
        }
        f.predict_step(STEP_S);
        let t_ns = (k as f64 * STEP_S * 1e9) as u64;
        let error = pns_heading_core::angles::wrap_pi(f.azimuth() - truth);
        if k > steps / 2 {
            out.azimuth_error_deg.push(error.to_degrees());
            out.azimuth_sigma_deg.push(f.sigma_azimuth().to_degrees());
        }
        let fix = AzimuthFix {
            azimuth_rad: truth + compass_noise.sample(&mut rng),
            sigma_rad: COMPASS_SIGMA_DEG.to_radians(),
            t_ns,
        };
        let reference = f.azimuth();
        let _: Considered = f.consider(fix, reference);
    }
    out.bias_error_dps = (f.bias() - true_bias).to_degrees();
    out.bias_sigma_dps = f.sigma_bias().to_degrees();
    out
}

/// RMS of error/sigma: 1 for an honest sigma.
fn z_rms(errors: &[f64], sigmas: &[f64]) -> f64 {
    let n = errors.len() as f64;
    (errors
        .iter()
        .zip(sigmas)
        .map(|(e, s)| (e / s).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

fn check(method: BiasMethod, max_bias_error_dps: f64) {
    let runs: Vec<Run> = (0..200).map(|seed| run(method, seed, 600.0)).collect();
    let bias_errors: Vec<f64> = runs.iter().map(|r| r.bias_error_dps).collect();
    let bias_sigmas: Vec<f64> = runs.iter().map(|r| r.bias_sigma_dps).collect();
    let rms_bias = (bias_errors.iter().map(|e| e * e).sum::<f64>() / 200.0).sqrt();
    assert!(
        rms_bias < max_bias_error_dps,
        "{method:?}: RMS bias error {rms_bias:.4} °/s over 200 seeds"
    );
    let z_bias = z_rms(&bias_errors, &bias_sigmas);

    assert!(
        (0.6..1.6).contains(&z_bias),
        "{method:?}: bias error / reported sigma has RMS {z_bias:.2}"
    );
    let (errors, sigmas): (Vec<f64>, Vec<f64>) = runs
        .iter()
        .flat_map(|r| {
            r.azimuth_error_deg
                .iter()
                .copied()
                .zip(r.azimuth_sigma_deg.iter().copied())
        })
        .unzip();
    let z_azimuth = z_rms(&errors, &sigmas);
    assert!(
        (0.5..1.6).contains(&z_azimuth),
        "{method:?}: azimuth error / reported sigma has RMS {z_azimuth:.2}"
    );
}

#[test]
fn unweighted_bias_converges_and_its_sigma_is_honest() {
    check(BiasMethod::Unweighted, 0.3);
}

#[test]
fn exponential_bias_converges_and_its_sigma_is_honest() {
    check(BiasMethod::Exponential, 0.2);
}

#[test]
fn kalman_bias_converges_and_its_sigma_is_honest() {
    check(BiasMethod::Kalman, 0.1);
}
