//! Local east/north/up around a reference point and WGS84 latitude and
//! longitude, with the ellipsoid's radii of curvature (good to centimetres
//! over the few kilometres a walk covers).

/// WGS84 semi-major axis, m.
const A: f64 = 6_378_137.0;
/// WGS84 first eccentricity squared.
const E2: f64 = 6.694_379_990_14e-3;

/// A reference point: the origin of east/north/up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Height, m.
    pub alt_m: f64,
}

impl Reference {
    /// Meridian and prime-vertical radii of curvature at the reference, m.
    fn radii(&self) -> (f64, f64) {
        let s = self.lat_deg.to_radians().sin();
        let w = (1.0 - E2 * s * s).sqrt();
        let prime_vertical = A / w;
        let meridian = A * (1.0 - E2) / (w * w * w);
        (meridian, prime_vertical)
    }

    /// Latitude and longitude, degrees, of a point `east_m`, `north_m` from the reference.
    pub fn to_lat_lon(&self, east_m: f64, north_m: f64) -> (f64, f64) {
        let (m, n) = self.radii();
        let h = self.alt_m;
        let lat = self.lat_deg + (north_m / (m + h)).to_degrees();
        let lon =
            self.lon_deg + (east_m / ((n + h) * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon)
    }

    /// East and north, m, of a latitude and longitude.
    pub fn to_east_north(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let (m, n) = self.radii();
        let h = self.alt_m;
        let north = (lat_deg - self.lat_deg).to_radians() * (m + h);
        let east =
            (lon_deg - self.lon_deg).to_radians() * (n + h) * self.lat_deg.to_radians().cos();
        (east, north)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn round_trip_is_exact_to_the_millimetre() {
        let r = Reference {
            lat_deg: 46.5191,
            lon_deg: 6.5668,
            alt_m: 400.0,
        };
        let (lat, lon) = r.to_lat_lon(1234.5, -678.9);
        let (e, n) = r.to_east_north(lat, lon);
        assert_abs_diff_eq!(e, 1234.5, epsilon = 1e-6);
        assert_abs_diff_eq!(n, -678.9, epsilon = 1e-6);
    }

    #[test]
    fn one_degree_of_latitude_is_about_111_km() {
        let r = Reference {
            lat_deg: 45.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        };
        let (_, north) = r.to_east_north(46.0, 0.0);
        assert!((north - 111_132.0).abs() < 200.0, "{north}");
    }
}
