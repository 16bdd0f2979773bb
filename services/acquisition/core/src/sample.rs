//! The sensor-source domain type: one IMU sample with whatever pressure and
//! GNSS data arrived with it. This is a CSV v1 row, and what every source
//! (simulator, recording, live sensors) produces.

/// One GNSS fix, as a receiver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// WGS84 latitude, degrees.
    pub lat_deg: f64,
    /// WGS84 longitude, degrees.
    pub lon_deg: f64,
    /// Height, metres (above the ellipsoid or mean sea level, as the source gives it).
    pub alt_m: f64,
    /// Horizontal accuracy (1-sigma), metres.
    pub hacc_m: f64,
    /// Vertical accuracy (1-sigma), metres; NaN when unknown.
    pub vacc_m: f64,
    /// Ground speed, m/s; NaN when unknown.
    pub speed_mps: f64,
    /// Course over ground, degrees clockwise from true north; NaN when unknown.
    pub course_deg: f64,
}

impl GnssFix {
    /// A fix with only position and horizontal accuracy known (CSV v1 core columns).
    pub fn position_only(lat_deg: f64, lon_deg: f64, alt_m: f64, hacc_m: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            alt_m,
            hacc_m,
            vacc_m: f64::NAN,
            speed_mps: f64::NAN,
            course_deg: f64::NAN,
        }
    }

    /// A receiver's position and accuracies, velocity unknown; the vertical
    /// accuracy is kept only with a height (a 2-D fix has neither).
    pub(crate) fn reported(
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
        hacc_m: f64,
        vacc_m: f64,
    ) -> Self {
        Self {
            vacc_m: if alt_m.is_finite() { vacc_m } else { f64::NAN },
            ..Self::position_only(lat_deg, lon_deg, alt_m, hacc_m)
        }
    }
}

/// One IMU sample in the body frame FRD (x forward, y right, z down), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawSample {
    /// Sensor time, nanoseconds from the start of the recording.
    pub t_ns: u64,
    /// Specific force, m/s². At rest and level: (0, 0, -9.81).
    pub acc_mps2: [f64; 3],
    /// Angular rate, rad/s.
    pub gyro_radps: [f64; 3],
    /// Magnetic field, µT.
    pub mag_ut: [f64; 3],
    /// Sensor temperature, °C; NaN when unknown.
    pub temperature_c: f64,
    /// Static pressure, Pa, on rows where a new barometer sample arrived.
    pub pressure_pa: Option<f64>,
    /// A GNSS fix, on rows where one arrived.
    pub gnss: Option<GnssFix>,
}

/// What a recording or simulation says about itself (CSV v1 `# key: value` lines).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metadata {
    /// Magnetic declination, degrees east of true north.
    pub declination_deg: Option<f64>,
    /// Latitude of the start point, degrees.
    pub reference_lat_deg: Option<f64>,
    /// Longitude of the start point, degrees.
    pub reference_lon_deg: Option<f64>,
    /// Height of the start point, metres.
    pub reference_alt_m: Option<f64>,
    /// Every `# key: value` pair in file order, the ones above included.
    pub entries: Vec<(String, String)>,
}
