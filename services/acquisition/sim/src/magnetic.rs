//! The magnetic world: the Earth field and the dipoles of the environment
//! (cars, pillars, radiators...), B = µ0/4π·(3(m·r̂)r̂ − m)/r³.

use crate::rng::Rng;
use crate::route::Geometry;
use crate::scenario::DipoleRule;
use nalgebra::Vector3;

/// µ0/4π in µT·m³/(A·m²).
const MU0_4PI_UT: f64 = 0.1;

/// Closest distance used in the dipole formula, m (the field inside an
/// object is not a dipole field).
const MIN_RANGE_M: f64 = 0.3;

/// The Earth field in NED from intensity, inclination and declination, µT.
pub(crate) fn earth_field_ned(
    intensity_ut: f64,
    inclination_deg: f64,
    declination_deg: f64,
) -> Vector3<f64> {
    let (si, ci) = inclination_deg.to_radians().sin_cos();
    let (sd, cd) = declination_deg.to_radians().sin_cos();
    Vector3::new(
        intensity_ut * ci * cd,
        intensity_ut * ci * sd,
        intensity_ut * si,
    )
}

/// A magnetic dipole in ENU metres from the start, moment in A·m² (ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Dipole {
    pub position_enu_m: [f64; 3],
    pub moment_enu_am2: [f64; 3],
}

impl Dipole {
    /// Field of this dipole at `p` (ENU), µT. Plain arithmetic: this runs
    /// for every dipole at every sample.
    fn field_at(&self, p: [f64; 3]) -> [f64; 3] {
        let [px, py, pz] = p;
        let [dx, dy, dz] = self.position_enu_m;
        let [mx, my, mz] = self.moment_enu_am2;
        let (rx, ry, rz) = (px - dx, py - dy, pz - dz);
        let r = (rx * rx + ry * ry + rz * rz).sqrt();
        let (ux, uy, uz) = if r > 0.0 {
            (rx / r, ry / r, rz / r)
        } else {
            (0.0, 0.0, 1.0)
        };
        let dist = r.max(MIN_RANGE_M);
        let k = MU0_4PI_UT / (dist * dist * dist);
        let mu = 3.0 * (mx * ux + my * uy + mz * uz);
        [k * (mu * ux - mx), k * (mu * uy - my), k * (mu * uz - mz)]
    }
}

/// Every dipole of a place.
#[derive(Debug, Clone, Default)]
pub(crate) struct Environment {
    pub dipoles: Vec<Dipole>,
}

impl Environment {
    /// Scatters dipoles along the route by the scenario's rules.
    /// `earth_dir_enu` is the unit Earth-field direction (induced moments
    /// lean towards it).
    pub(crate) fn generate(
        rules: &[DipoleRule],
        geometry: &Geometry,
        earth_dir_enu: &Vector3<f64>,
        scale: f64,
        rng: &mut Rng,
    ) -> Self {
        let mut dipoles = Vec::new();
        for rule in rules {
            let span = rule.s1_m - rule.s0_m;
            if span <= 0.0 {
                continue;
            }
            let mut s = rule.s0_m
                + rng.uniform(0.0, 1.0) * rng.uniform(rule.spacing_m.0, rule.spacing_m.1).min(span);
            while s <= rule.s1_m {
                let point = geometry.at(s);
                let (sn, cs) = point.course.sin_cos();
                let mut lateral = rng.uniform(rule.lateral_m.0, rule.lateral_m.1);
                if rule.both_sides && rng.uniform(0.0, 1.0) < 0.5 {
                    lateral = -lateral;
                }
                let dz = rng.uniform(rule.dz_m.0, rule.dz_m.1);
                let position = Vector3::new(
                    point.en[0] + lateral * cs,
                    point.en[1] - lateral * sn,
                    point.up[0] + dz,
                );
                let (lo, hi) = (
                    rule.moment_am2.0.max(1e-3).ln(),
                    rule.moment_am2.1.max(1e-3).ln(),
                );
                let magnitude = rng.uniform(lo, hi).exp() * scale;
                let random = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss());
                let random = if random.norm() > 0.0 {
                    random / random.norm()
                } else {
                    Vector3::z()
                };
                let dir = earth_dir_enu * rule.alignment + random;
                let dir = if dir.norm() > 0.0 {
                    dir / dir.norm()
                } else {
                    Vector3::z()
                };
                let moment = dir * magnitude;
                dipoles.push(Dipole {
                    position_enu_m: [position.x, position.y, position.z],
                    moment_enu_am2: [moment.x, moment.y, moment.z],
                });
                s += rng.uniform(rule.spacing_m.0, rule.spacing_m.1).max(0.1);
            }
        }
        Self { dipoles }
    }

    /// Total field of the environment at `p` (ENU), µT, ENU.
    pub(crate) fn field_enu(&self, p: [f64; 3]) -> [f64; 3] {
        let mut b = [0.0; 3];
        for d in &self.dipoles {
            let [x, y, z] = d.field_at(p);
            b = [b[0] + x, b[1] + y, b[2] + z];
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn dipole_on_axis_field_is_two_m_over_r_cubed() {
        let d = Dipole {
            position_enu_m: [0.0; 3],
            moment_enu_am2: [0.0, 0.0, 500.0],
        };
        let b = d.field_at([0.0, 0.0, 2.0]);
        assert_relative_eq!(b[2], 0.1 * 2.0 * 500.0 / 8.0, epsilon = 1e-12);
        let side = d.field_at([2.0, 0.0, 0.0]);
        assert_relative_eq!(side[2], -0.1 * 500.0 / 8.0, epsilon = 1e-12);
        assert_relative_eq!(side[0], 0.0, epsilon = 1e-12);
    }

    #[test]
    fn earth_field_points_down_and_north_in_the_north() {
        let b = earth_field_ned(47.5, 63.0, 2.5);
        assert_relative_eq!(b.norm(), 47.5, epsilon = 1e-12);
        assert_relative_eq!(b.z.atan2(b.x.hypot(b.y)).to_degrees(), 63.0, epsilon = 1e-9);
        assert_relative_eq!(b.y.atan2(b.x).to_degrees(), 2.5, epsilon = 1e-9);
    }
}
