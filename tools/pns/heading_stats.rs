//! Statistics of scores across seeds (heading here, navigation in
//! `nav_eval`): medians, and the worst seed named, because one bad unit
//! is what a mean hides.

use crate::heading_eval::Score;

/// One seed's score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedScore {
    /// The simulator seed.
    pub seed: u64,
    /// How the method did on it.
    pub score: Score,
}

/// A value and the seed it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfSeed {
    /// The value.
    pub value: f64,
    /// Its seed.
    pub seed: u64,
}

/// One method on one scenario across seeds. Medians skip seeds where a
/// value is not defined (NaN: a walk shorter than the settling time);
/// they are NaN when no seed has one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Seeds summarised.
    pub seeds: usize,
    /// Median of the heading RMS over the whole walk, degrees.
    pub rms_median_deg: f64,
    /// The largest heading RMS over the whole walk, degrees.
    pub rms_worst: Option<OfSeed>,
    /// Median of the RMS after the first 3 minutes of walking, degrees.
    pub rms_after_walking_median_deg: f64,
    /// Median of the RMS after the first 360° of turning, degrees.
    pub rms_after_turning_median_deg: f64,
    /// Median share of steps inside 2σ.
    pub inside_median: f64,
    /// The smallest share of steps inside 2σ.
    pub inside_min: Option<OfSeed>,
    /// Median end-point error, m.
    pub end_error_median_m: f64,
    /// The largest end-point error, m.
    pub end_error_worst: Option<OfSeed>,
}

/// Median of the finite values (the mean of the middle two for an even
/// count); NaN when there are none.
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match (v.get(n / 2), n.checked_sub(1).and_then(|i| v.get(i / 2))) {
        (Some(hi), Some(lo)) if n.is_multiple_of(2) => 0.5 * (lo + hi),
        (Some(mid), _) => *mid,
        _ => f64::NAN,
    }
}

/// The seed with the largest finite value (with `largest` false: the
/// smallest) of `(seed, value)` pairs; on a tie the first.
pub fn extreme(values: impl IntoIterator<Item = (u64, f64)>, largest: bool) -> Option<OfSeed> {
    let mut best: Option<OfSeed> = None;
    for (seed, v) in values {
        let better = best.is_none_or(|b| if largest { v > b.value } else { v < b.value });
        if v.is_finite() && better {
            best = Some(OfSeed { value: v, seed });
        }
    }
    best
}

/// The statistics of one method's scores across seeds.
pub fn summarize(scores: &[SeedScore]) -> Summary {
    let med = |f: fn(&Score) -> f64| median(scores.iter().map(|s| f(&s.score)));
    let worst = |f: fn(&Score) -> f64, largest: bool| {
        extreme(scores.iter().map(|s| (s.seed, f(&s.score))), largest)
    };
    Summary {
        seeds: scores.len(),
        rms_median_deg: med(|s| s.heading_rms_deg),
        rms_worst: worst(|s| s.heading_rms_deg, true),
        rms_after_walking_median_deg: med(|s| s.rms_after_walking_deg),
        rms_after_turning_median_deg: med(|s| s.rms_after_turning_deg),
        inside_median: med(|s| s.inside_two_sigma),
        inside_min: worst(|s| s.inside_two_sigma, false),
        end_error_median_m: med(|s| s.end_error_m),
        end_error_worst: worst(|s| s.end_error_m, true),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn scored(seed: u64, rms: f64, after: f64, inside: f64, end: f64) -> SeedScore {
        SeedScore {
            seed,
            score: Score {
                heading_rms_deg: rms,
                heading_max_deg: 2.0 * rms,
                rms_after_walking_deg: after,
                rms_after_turning_deg: 0.5 * after,
                inside_two_sigma: inside,
                end_error_m: end,
                distance_m: 1000.0,
                steps: 100,
            },
        }
    }

    #[test]
    fn median_of_odd_and_even_counts_and_of_nothing() {
        assert_eq!(median([3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median([4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median([5.0]), 5.0);
        assert_eq!(median([f64::NAN, 7.0, f64::INFINITY]), 7.0);
        assert!(median([]).is_nan());
        assert!(median([f64::NAN]).is_nan());
    }

    #[test]
    fn the_summary_names_the_worst_seed_and_the_least_honest() {
        let scores = [
            scored(1, 1.0, 0.8, 0.99, 5.0),
            scored(2, 9.0, f64::NAN, 0.40, 30.0),
            scored(3, 2.0, 1.2, 0.95, 4.0),
            scored(4, 3.0, 1.0, 0.40, 12.0),
            scored(5, 1.5, 0.9, 1.00, 6.0),
        ];
        let s = summarize(&scores);
        assert_eq!(s.seeds, 5);
        assert_eq!(s.rms_median_deg, 2.0);
        assert_eq!(
            s.rms_worst,
            Some(OfSeed {
                value: 9.0,
                seed: 2
            })
        );
        // seed 2 never settled: the median of the other four
        assert!((s.rms_after_walking_median_deg - 0.95).abs() < 1e-12);
        assert!((s.rms_after_turning_median_deg - 0.475).abs() < 1e-12);
        assert_eq!(s.inside_median, 0.95);
        // a tie goes to the first seed
        assert_eq!(
            s.inside_min,
            Some(OfSeed {
                value: 0.40,
                seed: 2
            })
        );
        assert_eq!(s.end_error_median_m, 6.0);
        assert_eq!(s.end_error_worst.unwrap().seed, 2);
    }

    #[test]
    fn no_seed_gives_undefined_statistics_not_zeros() {
        let s = summarize(&[]);
        assert_eq!(s.seeds, 0);
        assert!(s.rms_median_deg.is_nan());
        assert!(s.rms_worst.is_none() && s.inside_min.is_none());
    }
}
