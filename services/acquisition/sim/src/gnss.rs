//! GNSS receiver model and the ENU ↔ WGS84 mapping around the start point.

use crate::rng::{GaussMarkov, Rng};
use crate::scenario::Sky;
use crate::settings::GnssSettings;
use crate::smooth::wrap_deg;
use pns_acquisition_core::sample::GnssFix;

/// WGS84 semi-major axis, m.
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// Local tangent plane at the reference point: ENU metres to WGS84
/// degrees with the meridian and prime-vertical radii of curvature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LocalFrame {
    lat0_deg: f64,
    lon0_deg: f64,
    alt0_m: f64,
    m_plus_h: f64,
    n_plus_h_cos: f64,
}

impl LocalFrame {
    pub(crate) fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        let (s, c) = lat_deg.to_radians().sin_cos();
        let w = (1.0 - WGS84_E2 * s * s).sqrt();
        let m = WGS84_A * (1.0 - WGS84_E2) / (w * w * w);
        let n = WGS84_A / w;
        Self {
            lat0_deg: lat_deg,
            lon0_deg: lon_deg,
            alt0_m: alt_m,
            m_plus_h: m + alt_m,
            n_plus_h_cos: (n + alt_m) * c,
        }
    }

    /// (lat°, lon°, alt m) of an ENU point.
    pub(crate) fn lla(self, east_m: f64, north_m: f64, up_m: f64) -> (f64, f64, f64) {
        (
            self.lat0_deg + (north_m / self.m_plus_h).to_degrees(),
            self.lon0_deg + (east_m / self.n_plus_h_cos).to_degrees(),
            self.alt0_m + up_m,
        )
    }
}

/// One multipath burst: the error it adds rises and falls as a half sine.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Burst {
    elapsed_s: f64,
    duration_s: f64,
    /// Its error at the peak, east and north, m.
    peak_m: (f64, f64),
}

/// Multipath bursts in streets: a reflection off a facade pulls the fixes
/// aside for a while, more than the reported accuracy admits. From a
/// stream of its own, drawn at every epoch, so that without bursts the
/// other errors are what they were.
#[derive(Debug, Clone)]
struct Multipath {
    rng: Rng,
    burst: Option<Burst>,
}

impl Multipath {
    /// Advances by one epoch of `dt_s` under `sky`; the error the bursts
    /// add now (east, north, m).
    fn epoch(&mut self, s: &GnssSettings, sky: Sky, dt_s: f64) -> (f64, f64) {
        let starts = self.rng.uniform(0.0, 1.0) < s.multipath_per_min * dt_s / 60.0;
        let peak = s.multipath_error_m * self.rng.uniform(0.5, 1.0);
        let direction = self.rng.uniform(0.0, std::f64::consts::TAU);
        let duration_s = s.multipath_duration_s * self.rng.uniform(0.5, 1.5);
        if let Some(b) = &mut self.burst {
            b.elapsed_s += dt_s;
            if b.elapsed_s >= b.duration_s {
                self.burst = None;
            }
        }
        if self.burst.is_none() && starts && sky == Sky::Urban {
            self.burst = Some(Burst {
                elapsed_s: 0.0,
                duration_s,
                peak_m: (peak * direction.sin(), peak * direction.cos()),
            });
        }
        self.burst.map_or((0.0, 0.0), |b| {
            let f = (std::f64::consts::PI * b.elapsed_s / b.duration_s).sin();
            (f * b.peak_m.0, f * b.peak_m.1)
        })
    }
}

/// The receiver: correlated + white position errors, honest accuracies
/// but for multipath bursts, outages with re-acquisition.
#[derive(Debug, Clone)]
pub(crate) struct Receiver {
    settings: GnssSettings,
    frame: LocalFrame,
    walk: [GaussMarkov; 3],
    rng: Rng,
    multipath: Multipath,
    last_outage_s: Option<f64>,
}

impl Receiver {
    /// `rng`: the errors' stream and the multipath bursts'.
    pub(crate) fn new(settings: &GnssSettings, frame: LocalFrame, rng: [Rng; 2]) -> Self {
        let [mut rng, multipath] = rng;
        let dt = 1.0 / settings.rate_hz;
        let tau = settings.correlation_time_s;
        let walk = [
            GaussMarkov::new(&mut rng, tau, dt),
            GaussMarkov::new(&mut rng, tau, dt),
            GaussMarkov::new(&mut rng, tau, dt),
        ];
        Self {
            settings: settings.clone(),
            frame,
            walk,
            rng,
            multipath: Multipath {
                rng: multipath,
                burst: None,
            },
            last_outage_s: None,
        }
    }

    /// Tracks the sky at every sample; true when the receiver has a fix.
    pub(crate) fn track(&mut self, t_s: f64, sky: Sky) -> bool {
        if !self.settings.enabled || sky == Sky::Outage {
            self.last_outage_s = Some(t_s);
            return false;
        }
        self.last_outage_s
            .is_none_or(|t| t_s - t >= self.settings.reacquisition_s)
    }

    /// One fix epoch: advances the error processes and returns a fix when
    /// `available`. `pos` and `vel` are the true ENU position (m) and
    /// velocity (m/s).
    pub(crate) fn epoch(
        &mut self,
        available: bool,
        sky: Sky,
        pos: [f64; 3],
        vel: [f64; 2],
    ) -> Option<GnssFix> {
        for w in &mut self.walk {
            w.step(&mut self.rng);
        }
        let sigma_h = match sky {
            Sky::Urban => self.settings.urban_sigma_m,
            Sky::Open | Sky::Outage => self.settings.open_sky_sigma_m,
        };
        let white_h = self.settings.white_sigma_m;
        let vf = self.settings.vertical_factor;
        let axis = std::f64::consts::FRAC_1_SQRT_2;
        let [we, wn, wu] = self.walk.each_ref().map(GaussMarkov::value);
        let (ge, gn, gu) = (self.rng.gauss(), self.rng.gauss(), self.rng.gauss());
        let (burst_e, burst_n) =
            self.multipath
                .epoch(&self.settings, sky, 1.0 / self.settings.rate_hz);
        let err_e = axis * (sigma_h * we + white_h * ge) + burst_e;
        let err_n = axis * (sigma_h * wn + white_h * gn) + burst_n;
        let err_u = vf * (sigma_h * wu + white_h * gu);
        let jitter =
            (1.0 + self.settings.hacc_jitter_pct / 100.0 * self.rng.gauss()).clamp(0.6, 1.4);
        let admitted = self.settings.multipath_hacc_share * burst_e.hypot(burst_n);
        let hacc = sigma_h.hypot(white_h).hypot(admitted) * jitter;
        let ve = vel[0] + self.settings.speed_noise_mps * self.rng.gauss();
        let vn = vel[1] + self.settings.speed_noise_mps * self.rng.gauss();
        if !available {
            return None;
        }
        let (lat, lon, alt) = self
            .frame
            .lla(pos[0] + err_e, pos[1] + err_n, pos[2] + err_u);
        let fix = GnssFix {
            vacc_m: vf * hacc,
            ..GnssFix::position_only(lat, lon, alt, hacc)
        };
        // The velocity noise was drawn all the same: positions-only fixes
        // have the position errors of the fixes with velocity.
        if !self.settings.velocity {
            return Some(fix);
        }
        let speed = ve.hypot(vn);
        Some(GnssFix {
            speed_mps: speed,
            course_deg: if speed < 0.3 {
                f64::NAN
            } else {
                wrap_deg(ve.atan2(vn).to_degrees())
            },
            ..fix
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_degree_of_latitude_is_about_111_km() {
        let f = LocalFrame::new(46.5, 6.5, 0.0);
        let (lat, lon, _) = f.lla(0.0, 111_150.0, 0.0);
        assert!((lat - 47.5).abs() < 0.01, "{lat}");
        assert!((lon - 6.5).abs() < 1e-12);
        let (_, lon, _) = f.lla(76_700.0, 0.0, 0.0);
        assert!((lon - 7.5).abs() < 0.01, "{lon}");
    }

    fn east_north(fix: &GnssFix) -> (f64, f64) {
        let frame = 6_378_137.0f64;
        (
            (fix.lon_deg - 6.5).to_radians() * frame * 46.5f64.to_radians().cos(),
            (fix.lat_deg - 46.5).to_radians() * frame,
        )
    }

    #[test]
    fn multipath_bursts_pull_street_fixes_aside_more_than_their_hacc_admits() {
        use crate::rng::{Stream, stream};
        // The same receiver in streets and under open sky, both skies
        // with the same error: what differs is the bursts.
        let settings = GnssSettings {
            urban_sigma_m: 3.0,
            open_sky_sigma_m: 3.0,
            multipath_per_min: 1.0,
            multipath_error_m: 15.0,
            ..GnssSettings::default()
        };
        let frame = LocalFrame::new(46.5, 6.5, 0.0);
        let receiver = || {
            let rng = [stream(7, Stream::Gnss), stream(7, Stream::Multipath)];
            Receiver::new(&settings, frame, rng)
        };
        let (mut street, mut open) = (receiver(), receiver());
        let (mut in_burst, mut largest) = (0usize, 0.0f64);
        for _ in 0..3600 {
            let s = street.epoch(true, Sky::Urban, [0.0; 3], [0.0; 2]).unwrap();
            let o = open.epoch(true, Sky::Open, [0.0; 3], [0.0; 2]).unwrap();
            let ((se, sn), (oe, on)) = (east_north(&s), east_north(&o));
            let burst = (se - oe).hypot(sn - on);
            largest = largest.max(burst);
            in_burst += usize::from(burst > 0.1);
            // The hacc admits half of it (times the jitter).
            let admitted = (s.hacc_m.powi(2) - o.hacc_m.powi(2)).max(0.0).sqrt();
            assert!(admitted <= 0.7 * burst + 1e-9, "{admitted} of {burst}");
        }
        assert!((7.5..=15.0).contains(&largest), "{largest}");
        // A burst a minute of 10-30 s (mean 20 s): a third of the time.
        let share = in_burst as f64 / 3600.0;
        assert!((0.2..0.45).contains(&share), "{share}");
    }
}
