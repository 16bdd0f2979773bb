//! GNSS aiding: a fix is checked, gated against the last one (an
//! impossible jump), tested against the heading's path (whose rotation
//! checks the heading's sigma, [`crate::heading_check`]) and against the
//! filter (the Mahalanobis gate), and fused; fixes that keep disagreeing
//! with the filter re-initialise it. Heights calibrate the barometer. The
//! state here is what the fixes leave: the last one seen, when one was
//! last fused (Table 2's satellites), its height and course, the
//! rejections in a row, and the heading check's.

use crate::baro::Altimeter;
use crate::filter::{PositionFilter, Update};
use crate::geodesy::Reference;
use crate::heading_check::{HeadingCheck, HeadingPath};
use crate::{GnssInput, GnssSettings};

/// The last valid fix received, for the impossible-jump test.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SeenFix {
    t_ns: u64,
    east_m: f64,
    north_m: f64,
    hacc_m: f64,
}

/// What became of a fix in the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FixOutcome {
    /// Not placeable on the reference (non-finite east/north).
    Unplaceable,
    /// Further from the previous fix than a walker can go.
    Jump,
    /// Fused; `reset`: the position was re-initialised on it.
    Fused {
        /// The position was re-initialised on the fixes.
        reset: bool,
    },
    /// Rejected by the gate (or it left the filter unhealthy).
    Rejected {
        /// The position was re-initialised on the fixes (before the
        /// filter turned out unhealthy).
        reset: bool,
    },
}

/// Which GNSS information is recent at a time (Tables 1 and 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct GnssRecency {
    /// A fix was fused recently.
    pub fix: bool,
    /// A height was fused recently.
    pub height: bool,
    /// A course counted as a GPS azimuth recently.
    pub course: bool,
}

/// GNSS aiding: its state between fixes.
#[derive(Debug, Clone, Default)]
pub(crate) struct GnssAiding {
    seen_fix: Option<SeenFix>,
    last_fused_ns: Option<u64>,
    last_height_ns: Option<u64>,
    last_height_fused_ns: Option<u64>,
    last_course_ns: Option<u64>,
    rejected_in_row: u32,
    heading_check: HeadingCheck,
}

/// The fix is a horizontal position at all, and accurate enough.
pub(crate) fn usable(fix: &GnssInput, g: &GnssSettings) -> bool {
    !fix.flagged_invalid
        && fix.lat_deg.is_finite()
        && fix.lon_deg.is_finite()
        && fix.lat_deg.abs() <= 90.0
        && fix.lon_deg.abs() <= 180.0
        && fix.hacc_m.is_finite()
        && fix.hacc_m > 0.0
        && fix.hacc_m <= g.max_hacc_m
}

/// `since` is at most `window_s` before `t_ns`.
fn recent(t_ns: u64, since: Option<u64>, window_s: f64) -> bool {
    since.is_some_and(|s| t_ns.saturating_sub(s) as f64 * 1e-9 <= window_s)
}

impl GnssAiding {
    /// The first fix placed the start at (`east_m`, `north_m`).
    pub fn started_on(&mut self, fix: &GnssInput, east_m: f64, north_m: f64) {
        self.seen_fix = Some(SeenFix {
            t_ns: fix.t_ns,
            east_m,
            north_m,
            hacc_m: fix.hacc_m,
        });
        self.last_fused_ns = Some(fix.t_ns);
    }

    /// Gates and fuses `fix`; `offset` is how far the walker went since
    /// the last step (east, north, m); `path` is the heading's own path,
    /// whose rotation against the fixes checks the heading's sigma first.
    pub fn fuse(
        &mut self,
        g: &GnssSettings,
        fix: &GnssInput,
        reference: &Reference,
        filter: &mut PositionFilter,
        (offset, path): ((f64, f64), &HeadingPath),
    ) -> FixOutcome {
        let (e, n) = reference.to_east_north(fix.lat_deg, fix.lon_deg);
        if !(e.is_finite() && n.is_finite()) {
            return FixOutcome::Unplaceable;
        }
        if self.jumped(g, fix, e, n) {
            // A jump breaks the chain of fixes that agree with each other.
            self.rejected_in_row = 0;
            return FixOutcome::Jump;
        }
        let (offset_e, offset_n) = offset;
        let offset = offset_e.hypot(offset_n);
        let white = (g.white_sigma_m * g.white_sigma_m / 2.0 + (0.3 * offset).powi(2)).sqrt();
        let correlated =
            ((fix.hacc_m * fix.hacc_m - g.white_sigma_m * g.white_sigma_m).max(0.01) / 2.0).sqrt();
        let z = (e - offset_e, n - offset_n);
        let doubt = self.heading_check.fix(g, fix.t_ns, z, fix.hacc_m, path);
        filter.doubt_heading(doubt);
        let backup = filter.clone();
        let mut outcome = filter.gnss(z, correlated, white, g.gate_chi2);
        let mut reset = false;
        if matches!(outcome, Update::Rejected(_))
            && self.rejected_in_row + 1 >= g.reset_after_rejections
        {
            (outcome, reset) = after_rejections(g, fix, filter, z, correlated, white);
        }
        if !filter.is_healthy() {
            *filter = backup;
            outcome = Update::Rejected(f64::NAN);
        }
        match outcome {
            Update::Accepted(_) => {
                self.fused(g, fix);
                FixOutcome::Fused { reset }
            }
            Update::Rejected(_) => {
                self.rejected_in_row = self.rejected_in_row.saturating_add(1);
                FixOutcome::Rejected { reset }
            }
        }
    }

    /// Two fixes further apart than a walker can go are a jump; the fix
    /// at (`e`, `n`) is the one seen from now on.
    fn jumped(&mut self, g: &GnssSettings, fix: &GnssInput, e: f64, n: f64) -> bool {
        let jump = self.seen_fix.is_some_and(|s| {
            let dt = fix.t_ns.saturating_sub(s.t_ns) as f64 * 1e-9;
            let d = (e - s.east_m).hypot(n - s.north_m);
            d > g.max_speed_mps * dt + 3.0 * (s.hacc_m + fix.hacc_m)
        });
        self.seen_fix = Some(SeenFix {
            t_ns: fix.t_ns,
            east_m: e,
            north_m: n,
            hacc_m: fix.hacc_m,
        });
        jump
    }

    fn fused(&mut self, g: &GnssSettings, fix: &GnssInput) {
        self.rejected_in_row = 0;
        self.last_fused_ns = Some(fix.t_ns);
        if fix.speed_mps.is_finite()
            && fix.speed_mps >= g.course_min_speed_mps
            && fix.course_deg.is_finite()
        {
            self.last_course_ns = Some(fix.t_ns);
        }
    }

    /// A fused fix's height calibrates the barometer (when the reference's
    /// height is known).
    pub fn height(
        &mut self,
        g: &GnssSettings,
        fix: &GnssInput,
        reference: &Reference,
        altimeter: &mut Altimeter,
    ) {
        if !(g.use_height
            && fix.has_height
            && fix.alt_m.is_finite()
            && fix.vacc_m.is_finite()
            && fix.vacc_m > 0.0)
        {
            return;
        }
        // Heights a few seconds apart share most of their error: each one
        // counts for the fraction of a correlation time it covers.
        let dt = self.last_height_ns.map_or(g.correlation_s, |t| {
            fix.t_ns.saturating_sub(t) as f64 * 1e-9
        });
        self.last_height_ns = Some(fix.t_ns);
        let inflation = (g.correlation_s / dt.max(1e-3)).max(1.0).sqrt();
        if altimeter.gnss_up(
            fix.t_ns,
            fix.alt_m - reference.alt_m,
            fix.vacc_m * inflation,
            g.gate_chi2,
        ) {
            self.last_height_fused_ns = Some(fix.t_ns);
        }
    }

    /// What of GNSS is recent at `t_ns`, within `window_s`.
    pub fn recency(&self, t_ns: u64, window_s: f64) -> GnssRecency {
        GnssRecency {
            fix: recent(t_ns, self.last_fused_ns, window_s),
            height: recent(t_ns, self.last_height_fused_ns, window_s),
            course: recent(t_ns, self.last_course_ns, window_s),
        }
    }

    /// The fixes doubt the heading: their path is turned from the
    /// heading's by more than its sigma allows.
    pub fn heading_doubted(&self) -> bool {
        self.heading_check.doubted()
    }

    /// Seconds since the last fused fix at `t_ns` (NaN: none yet).
    pub fn since_fused_s(&self, t_ns: u64) -> f64 {
        self.last_fused_ns
            .map_or(f64::NAN, |f| t_ns.saturating_sub(f) as f64 * 1e-9)
    }
}

/// The gate refused the last `reset_after_rejections` fixes: either the
/// filter was too sure of the receiver's error, or the position is wrong.
/// Returns the outcome of fusing `z` again, and whether the position was
/// re-initialised on it.
fn after_rejections(
    g: &GnssSettings,
    fix: &GnssInput,
    filter: &mut PositionFilter,
    z: (f64, f64),
    correlated: f64,
    white: f64,
) -> (Update, bool) {
    let (pe, pn) = filter.position();
    let miss = (z.0 - pe).powi(2) + (z.1 - pn).powi(2);
    if miss <= (3.0 * fix.hacc_m).powi(2) {
        // The fixes agree with each other, not with the filter, by
        // no more than their own accuracy allows: what the filter
        // was too sure of is the receiver's slowly varying error
        // (indoors it wanders by metres over a minute), not the
        // position. Snapping the position onto them would carry
        // the receiver's error into the track and its sigma.
        filter.inflate_gnss_error(miss);
        (filter.gnss(z, correlated, white, g.gate_chi2), false)
    } else {
        // Further off than any of them claims to be: the position
        // is what is wrong.
        filter.inflate_position(miss + fix.hacc_m * fix.hacc_m);
        (filter.gnss(z, correlated, white, f64::INFINITY), true)
    }
}

/// The paper's two travelled distances, dead reckoning and GNSS, must
/// agree within what the step model's prior allows. Were the model
/// right, the scale's departure from its prior would be χ²(1) on the
/// variance the fixes took off it; beyond `gate_chi2` (4σ by default)
/// the fixes are what is wrong (an indoor receiver lags and moves less
/// than the walker, steadily, fix after fix), and what they taught of
/// the scale is dropped. True when it was.
pub(crate) fn scale_beyond_gate(
    filter: &mut PositionFilter,
    prior: (f64, f64),
    gate_chi2: f64,
) -> bool {
    let beyond = filter.scale_departure(prior).is_some_and(|d| d > gate_chi2);
    if beyond {
        filter.reset_scale(prior);
    }
    beyond
}
