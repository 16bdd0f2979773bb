//! GNSS aiding holds the track whatever the heading says of itself: a
//! heading tens of degrees off that claims a sigma of 1.5° (an
//! uncalibrated compass that believes itself) must not carry a track aided
//! by 1 Hz fixes of a few metres away from them, nor make it claim to be
//! better than it is. The receiver, the walk and the heading's error are
//! drawn per seed.

use super::{REF, fix, step};
use crate::{GnssInput, NavSettings, Navigator, Trust};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

/// The step the frequency model gives at 2 Hz, m: the walker steps it.
const STEP_M: f64 = 0.82;

/// How the heading is wrong.
#[derive(Debug, Clone, Copy)]
enum HeadingError {
    /// By a constant, deg.
    Constant(f64),
    /// As an unknown hard iron makes it: a sinusoid of the azimuth with
    /// this amplitude, deg, and a phase drawn per seed.
    HardIron(f64),
}

/// What one walk gave.
#[derive(Debug)]
struct Outcome {
    hacc_m: f64,
    p95_m: f64,
    inside_two_sigma: f64,
    doubted: f64,
}

/// Walks an out-and-back of about 1.3 km through streets (a corner every
/// 80-150 m, a U-turn at the end) at 2 steps a second; the heading is off
/// by `error` and claims `sigma_deg`. The receiver gives 1 Hz positions
/// only, its hacc and correlation time drawn per seed, its error mostly
/// slowly varying (first-order Gauss-Markov) with a white part.
fn walk(seed: u64, error: HeadingError, sigma_deg: f64) -> Outcome {
    let mut rng = Pcg64::seed_from_u64(seed);
    let hacc = rng.random_range(2.0..5.0);
    let tau_s: f64 = rng.random_range(20.0..60.0);
    let phase = rng.random_range(0.0..360.0f64);
    let mut legs = Vec::new();
    let (mut azimuth, mut out_m) = (rng.random_range(0.0..360.0f64), 0.0);
    while out_m < 650.0 {
        let length = rng.random_range(80.0..150.0);
        legs.push((azimuth, length));
        out_m += length;
        azimuth += if rng.random_bool(0.5) { 90.0 } else { -90.0 };
    }
    let back: Vec<_> = legs.iter().rev().map(|&(a, l)| (a + 180.0, l)).collect();
    legs.extend(back);

    let mut gauss = move || -> f64 { rng.sample(StandardNormal) };
    let (slow, white) = (0.95 * hacc / 2f64.sqrt(), 0.3 * hacc / 2f64.sqrt());
    let phi = (-1.0 / tau_s).exp();
    let (mut receiver_e, mut receiver_n) = (slow * gauss(), slow * gauss());
    let mut nav = Navigator::new(NavSettings::default(), Some(REF)).unwrap();
    let (mut t, mut east, mut north, mut next_fix) = (0.0f64, 0.0, 0.0, 1.0);
    let (mut errors, mut inside, mut doubted) = (Vec::new(), 0usize, 0usize);
    for (azimuth, length) in legs {
        let heading = azimuth
            + match error {
                HeadingError::Constant(deg) => deg,
                HeadingError::HardIron(deg) => deg * (azimuth - phase).to_radians().sin(),
            };
        for _ in 0..(length / STEP_M).round() as usize {
            t += 0.5;
            east += STEP_M * azimuth.to_radians().sin();
            north += STEP_M * azimuth.to_radians().cos();
            let mut walked = step(t, heading);
            walked.sigma_azimuth_rad = sigma_deg.to_radians();
            let s = nav.on_step(&walked, Trust::default());
            let error = (s.east_m - east).hypot(s.north_m - north);
            errors.push(error);
            inside += usize::from(error <= 2.0 * s.sigma_east_m.hypot(s.sigma_north_m));
            doubted += usize::from(s.flags.heading_doubted);
            if t >= next_fix {
                next_fix += 1.0;
                let fresh = (1.0 - phi * phi).sqrt() * slow;
                receiver_e = phi * receiver_e + fresh * gauss();
                receiver_n = phi * receiver_n + fresh * gauss();
                let (e, n) = (
                    east + receiver_e + white * gauss(),
                    north + receiver_n + white * gauss(),
                );
                // Positions only, as many receivers give.
                nav.on_gnss(&GnssInput {
                    speed_mps: f64::NAN,
                    course_deg: f64::NAN,
                    has_height: false,
                    ..fix(t, &REF, e, n, hacc)
                });
            }
        }
    }
    let steps = errors.len() as f64;
    errors.sort_by(f64::total_cmp);
    Outcome {
        hacc_m: hacc,
        p95_m: errors[(0.95 * steps) as usize],
        inside_two_sigma: inside as f64 / steps,
        doubted: doubted as f64 / steps,
    }
}

#[test]
fn a_heading_tens_of_degrees_off_that_claims_one_and_a_half_stays_on_the_fixes() {
    // Without the heading check: p95 5-8 times the hacc (28 m with 4.5 m
    // fixes), 0-2 % of the steps inside 2σ.
    for error in [HeadingError::Constant(35.0), HeadingError::HardIron(35.0)] {
        for seed in 1..=10 {
            let w = walk(seed, error, 1.5);
            println!("{error:?} seed {seed}: {w:?}");
            assert!(
                w.p95_m <= 3.5 * w.hacc_m,
                "{error:?} seed {seed}: p95 {:.1} m with fixes of {:.1} m",
                w.p95_m,
                w.hacc_m
            );
            assert!(
                w.inside_two_sigma >= 0.75,
                "{error:?} seed {seed}: {:.0} % inside 2σ",
                100.0 * w.inside_two_sigma
            );
            assert!(w.doubted > 0.5, "{error:?} seed {seed}: {w:?}");
        }
    }
}

#[test]
fn a_heading_as_good_as_it_says_is_believed() {
    for seed in 1..=10 {
        let w = walk(seed, HeadingError::Constant(0.0), 1.5);
        println!("seed {seed}: {w:?}");
        assert!(w.doubted < 0.05, "seed {seed}: {w:?}");
        assert!(w.p95_m <= 2.0 * w.hacc_m, "seed {seed}: {w:?}");
    }
}
