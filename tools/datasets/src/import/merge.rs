//! Asynchronous sensor streams onto the accelerometer's timeline (CSV v1):
//! one row per accelerometer sample; the gyroscope and the magnetometer
//! linearly interpolated at its time (rows outside their span are dropped:
//! nothing is extrapolated); pressure and GNSS on the first row at or after
//! their own time, so a row carries them only when a new sample arrived.

use super::AxisMap;
use pns_acquisition_core::{GnssFix, RawSample};

/// One stream's samples: time (s, the output's time base) and a value,
/// in increasing time (the readers skip and report lines that are not).
pub type Series<T> = Vec<(f64, T)>;

/// Every stream of a recording, in the device's axes and SI units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Streams {
    /// Specific force, m/s².
    pub acc: Series<[f64; 3]>,
    /// Angular rate, rad/s.
    pub gyro: Series<[f64; 3]>,
    /// Magnetic field, µT.
    pub mag: Series<[f64; 3]>,
    /// Static pressure, Pa.
    pub pressure: Series<f64>,
    /// GNSS fixes.
    pub gnss: Series<GnssFix>,
}

/// What the merge dropped or had to bend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MergeCounts {
    /// Rows written.
    pub rows: u64,
    /// Accelerometer samples outside the gyroscope's or magnetometer's
    /// span (they cannot be interpolated there), dropped.
    pub outside_span: u64,
    /// Rows whose gyroscope or magnetometer value bridges a gap of more
    /// than [`GAP_FACTOR`] times that stream's median interval (kept:
    /// interpolated across the gap).
    pub across_gaps: u64,
    /// Pressure samples after the last row, dropped.
    pub pressure_after_end: u64,
    /// Pressure samples that shared a row with a later one (the later is kept).
    pub pressure_superseded: u64,
    /// GNSS fixes after the last row, dropped.
    pub gnss_after_end: u64,
    /// GNSS fixes that shared a row with a later one (the later is kept).
    pub gnss_superseded: u64,
}

/// An interval this many times the median one is a gap.
pub const GAP_FACTOR: f64 = 5.0;

/// Linear interpolation in one increasing series, walked forward.
struct Interpolator<'a> {
    series: &'a [(f64, [f64; 3])],
    next: usize,
    gap_s: f64,
}

impl<'a> Interpolator<'a> {
    fn new(series: &'a [(f64, [f64; 3])]) -> Self {
        let mut intervals: Vec<f64> = series
            .windows(2)
            .filter_map(|w| match w {
                [a, b] => Some(b.0 - a.0),
                _ => None,
            })
            .collect();
        intervals.sort_by(f64::total_cmp);
        let median = intervals
            .get(intervals.len() / 2)
            .copied()
            .unwrap_or(f64::INFINITY);
        Self {
            series,
            next: 0,
            gap_s: GAP_FACTOR * median,
        }
    }

    /// The value at `t` (and whether it bridges a gap), or None outside the span.
    fn at(&mut self, t: f64) -> Option<([f64; 3], bool)> {
        let (first, last) = (self.series.first()?, self.series.last()?);
        if t < first.0 || t > last.0 {
            return None;
        }
        // The first sample at or after t.
        while self.series.get(self.next).is_some_and(|s| s.0 < t) {
            self.next += 1;
        }
        let after = self.series.get(self.next)?;
        if after.0 == t || self.next == 0 {
            return Some((after.1, false));
        }
        let before = self.series.get(self.next - 1)?;
        let span = after.0 - before.0;
        let w = (t - before.0) / span;
        let v = [0, 1, 2].map(|i| {
            let (a, b) = (before.1.get(i).copied(), after.1.get(i).copied());
            let (a, b) = (a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN));
            a + (b - a) * w
        });
        Some((v, span > self.gap_s))
    }
}

/// Merges `streams` into CSV v1 rows in FRD (`axes`). Times must be
/// non-negative seconds on the output's time base.
pub fn merge(streams: &Streams, axes: &AxisMap) -> (Vec<RawSample>, MergeCounts) {
    let mut counts = MergeCounts::default();
    let mut gyro = Interpolator::new(&streams.gyro);
    let mut mag = Interpolator::new(&streams.mag);
    let mut rows: Vec<RawSample> = Vec::with_capacity(streams.acc.len());
    let mut times: Vec<f64> = Vec::with_capacity(streams.acc.len());
    for &(t, acc) in &streams.acc {
        let (Some((g, g_gap)), Some((m, m_gap)), Some(t_ns)) =
            (gyro.at(t), mag.at(t), super::seconds_to_ns(t))
        else {
            counts.outside_span += 1;
            continue;
        };
        if rows.last().is_some_and(|r| r.t_ns >= t_ns) {
            // Two samples within a nanosecond: the row would not increase.
            counts.outside_span += 1;
            continue;
        }
        if g_gap || m_gap {
            counts.across_gaps += 1;
        }
        rows.push(RawSample {
            t_ns,
            acc_mps2: axes.apply(acc),
            gyro_radps: axes.apply(g),
            mag_ut: axes.apply(m),
            temperature_c: f64::NAN,
            pressure_pa: None,
            gnss: None,
        });
        times.push(t);
    }
    // The first row at or after each event's time.
    let row_of = |t: f64| times.partition_point(|&r| r < t);
    let (superseded, after_end) =
        place(&mut rows, row_of, &streams.pressure, |r| &mut r.pressure_pa);
    counts.pressure_superseded += superseded;
    counts.pressure_after_end += after_end;
    let (superseded, after_end) = place(&mut rows, row_of, &streams.gnss, |r| &mut r.gnss);
    counts.gnss_superseded += superseded;
    counts.gnss_after_end += after_end;
    counts.rows = rows.len() as u64;
    (rows, counts)
}

/// Puts each event into the slot of the row `row_of` its time; how many
/// replaced an earlier event of the same row, and how many came after the
/// last row.
fn place<T: Copy>(
    rows: &mut [RawSample],
    row_of: impl Fn(f64) -> usize,
    events: &[(f64, T)],
    slot: impl Fn(&mut RawSample) -> &mut Option<T>,
) -> (u64, u64) {
    let (mut superseded, mut after_end) = (0, 0);
    for &(t, event) in events {
        match rows.get_mut(row_of(t)) {
            Some(row) => {
                if slot(row).replace(event).is_some() {
                    superseded += 1;
                }
            }
            None => after_end += 1,
        }
    }
    (superseded, after_end)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn v(x: f64) -> [f64; 3] {
        [x, 2.0 * x, -x]
    }

    #[test]
    fn gyro_and_mag_are_interpolated_events_land_on_the_next_row() {
        let streams = Streams {
            acc: (0..10).map(|k| (0.1 * k as f64, v(9.0))).collect(),
            // The gyro starts late and runs at 2/3 of the rate: row 0 goes.
            gyro: (0..20)
                .map(|k| (0.05 + 0.15 * k as f64, v(k as f64)))
                .collect(),
            mag: (0..12).map(|k| (0.1 * k as f64 - 0.05, v(10.0))).collect(),
            pressure: vec![(0.31, 1000.0), (0.35, 1001.0), (2.0, 5.0)],
            gnss: vec![(0.0, GnssFix::position_only(1.0, 2.0, 3.0, 4.0))],
        };
        let (rows, counts) = merge(&streams, &AxisMap::IDENTITY);
        assert_eq!(rows.len(), 9);
        assert_eq!(counts.outside_span, 1);
        assert_eq!(rows[0].t_ns, 100_000_000);
        // t = 0.4 lies between gyro samples 2 (0.35) and 3 (0.50): 2 + 1/3.
        let g = rows[3].gyro_radps[0];
        assert!((g - (2.0 + 1.0 / 3.0)).abs() < 1e-9, "{g}");
        assert_eq!(rows[3].gyro_radps[2], -g);
        // 0.31 and 0.35 both fall on the row at 0.4: the later one stays.
        assert_eq!(rows[3].pressure_pa, Some(1001.0));
        assert_eq!(counts.pressure_superseded, 1);
        assert_eq!(counts.pressure_after_end, 1);
        assert_eq!(rows.iter().filter(|r| r.pressure_pa.is_some()).count(), 1);
        // A fix before the first row goes on the first row.
        assert!(rows[0].gnss.is_some());
        assert_eq!(rows.iter().filter(|r| r.gnss.is_some()).count(), 1);
    }

    #[test]
    fn a_gap_is_bridged_and_counted() {
        let mut gyro: Series<[f64; 3]> = (0..5).map(|k| (0.1 * k as f64, v(0.0))).collect();
        gyro.push((2.0, v(1.0)));
        let streams = Streams {
            acc: vec![(0.2, v(9.0)), (1.0, v(9.0))],
            gyro,
            mag: vec![(0.0, v(1.0)), (3.0, v(1.0))],
            ..Streams::default()
        };
        let (rows, counts) = merge(&streams, &AxisMap::IDENTITY);
        assert_eq!(rows.len(), 2);
        // The row at 1.0 s lies in the gyro's 1.6 s gap; the magnetometer's
        // two samples 3 s apart are its normal interval.
        assert_eq!(counts.across_gaps, 1);
        assert!((rows[1].gyro_radps[0] - 0.375).abs() < 1e-12);
    }

    #[test]
    fn empty_streams_give_no_rows() {
        let (rows, counts) = merge(&Streams::default(), &AxisMap::IDENTITY);
        assert!(rows.is_empty());
        assert_eq!(counts.rows, 0);
    }
}
