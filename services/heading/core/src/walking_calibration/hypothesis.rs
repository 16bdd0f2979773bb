//! One hypothesis of the walking calibration: an extended Kalman filter on
//! the seven numbers (v, o, E) of the model h = (I + E)·R(g)·v + o and the
//! unit's misalignment m against the walking direction, with the log of
//! its weight in the mixture.
//!
//! One filter alone linearises the model about its own estimate. When the
//! hard iron is as strong as the Earth's horizontal field (a belt unit's
//! can be), the first windows leave the direction of v anywhere on the
//! circle, and a filter linearised 90° from the truth shrinks its
//! covariance as if it had moved there: a confident wrong compass. Each
//! hypothesis therefore starts at its own direction of v, a sector of the
//! circle narrow enough for the linearisation to hold, and the windows
//! weigh them.

use crate::compass::{Horizontal, HorizontalCalibration};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector3};

pub(super) type State = SVector<f64, 8>;
type Covariance = SMatrix<f64, 8, 8>;
type Jacobian = SMatrix<f64, 2, 8>;
type Row = SMatrix<f64, 1, 8>;

/// Indices of the state: v (2), o (2), E (ex, ey, exy), m.
///
/// m is what a GNSS course sees of the compass as a constant: the unit's
/// magnetic azimuth less the course's (with the nominal mounting and the
/// declination), that is the magnetometer's yaw against the IMU, the
/// mounting's error and the declination model's. Only courses observe
/// it; the windows' ellipse fixes v's direction on its own once the walk
/// has turned, so the courses' constant part goes to m instead of
/// bending the hard iron, and while the walk has not turned they fix
/// v − m, which is all the walking direction needs.
const V: usize = 0;
const O: usize = 2;
const E: usize = 4;
const M: usize = 7;

/// A window as one hypothesis predicts it.
#[derive(Debug, Clone, Copy)]
pub(super) struct WindowInnovation {
    j: Jacobian,
    s_inv: Matrix2<f64>,
    innovation: Vector2<f64>,
    /// Squared Mahalanobis distance of the innovation.
    pub(super) chi2: f64,
    /// ln det of the innovation covariance.
    pub(super) log_det: f64,
}

/// A scalar observation (an azimuth of v) as one hypothesis predicts it.
#[derive(Debug, Clone, Copy)]
pub(super) struct ScalarInnovation {
    j: Row,
    innovation: f64,
    /// Innovation variance.
    pub(super) s: f64,
    r: f64,
}

impl ScalarInnovation {
    pub(super) fn chi2(&self) -> f64 {
        self.innovation * self.innovation / self.s
    }
}

/// What a hypothesis starts from besides the first window.
#[derive(Debug, Clone, Copy)]
pub(super) struct Start {
    /// The window's noise variance per axis, µT².
    pub(super) noise: f64,
    /// 1-sigma of the hypothesis's direction of v, rad.
    pub(super) direction_sigma_rad: f64,
    /// Variance of the World Magnetic Model's horizontal intensity, µT²,
    /// when known.
    pub(super) magnitude_variance: Option<f64>,
    /// 1-sigma per axis of the prior's hard iron, µT.
    pub(super) hard_iron_sigma_ut: f64,
}

/// One Gaussian of the mixture.
#[derive(Debug, Clone, Copy)]
pub(super) struct Hypothesis {
    x: State,
    p: Covariance,
    /// ln of the weight, relative to the best hypothesis's.
    pub(super) log_weight: f64,
}

impl Hypothesis {
    /// The prior: the profile's calibration and the misalignment `m`
    /// (mean, 1-sigma, rad), with a hard iron, a soft iron and a
    /// misalignment of a unit of this class about them, v not known at all.
    pub(super) fn prior(
        prior: &HorizontalCalibration,
        m: (f64, f64),
        sigma_o_ut: f64,
        sigma_e: f64,
    ) -> Self {
        let (a, c) = (matrix(prior), offsets(prior));
        let deformation = a.try_inverse().unwrap_or_else(Matrix2::identity);
        let o = -(deformation * c);
        let e = deformation - Matrix2::identity();
        let mut x = State::zeros();
        x.fixed_rows_mut::<2>(O).copy_from(&o);
        x.fixed_rows_mut::<3>(E)
            .copy_from(&Vector3::new(e.m11, e.m22, 0.5 * (e.m12 + e.m21)));
        x.fixed_rows_mut::<1>(M).fill(m.0);
        let mut diagonal = State::zeros();
        diagonal
            .fixed_rows_mut::<2>(O)
            .fill(sigma_o_ut * sigma_o_ut);
        diagonal.fixed_rows_mut::<3>(E).fill(sigma_e * sigma_e);
        diagonal.fixed_rows_mut::<1>(M).fill(m.1 * m.1);
        Self {
            x,
            p: Covariance::from_diagonal(&diagonal),
            log_weight: 0.0,
        }
    }

    /// The prior given the first window `h` at gyro azimuth `g`, on the
    /// hypothesis that the window's calibrated field is `u` (its direction
    /// within the start's sigma, its length the horizontal intensity):
    /// the hard iron is what the window leaves, the weight how likely the
    /// prior makes that hard iron. All updates are taken at the point they
    /// are linearised about, so they hold exactly.
    pub(super) fn started(&self, h: Vector2<f64>, g: f64, u: Vector2<f64>, start: &Start) -> Self {
        let (noise, sigma_o_ut) = (start.noise, start.hard_iron_sigma_ut);
        let mut next = *self;
        let deformation = Matrix2::identity() + self.deformation();
        let o = h - deformation * u;
        next.x
            .fixed_rows_mut::<2>(V)
            .copy_from(&(rotation(g).transpose() * u));
        next.x.fixed_rows_mut::<2>(O).copy_from(&o);
        let wide = (4.0 * (sigma_o_ut + u.norm())).powi(2);
        next.p.fixed_view_mut::<2, 2>(V, V).fill_diagonal(wide);
        if let Some(window) = next.window_innovation(h, g, noise) {
            next.correct(&window, noise);
        }
        let v = next.field();
        let n2 = v.norm_squared();
        if let Some(r) = start.magnitude_variance
            && n2 > 1.0
        {
            next.correct_scalar(&next.scalar(along_v(v / n2.sqrt()), 0.0, r));
        }
        if n2 > 1.0 {
            let across = along_v(Vector2::new(v.y, -v.x) / n2);
            next.correct_scalar(&next.scalar(across, 0.0, start.direction_sigma_rad.powi(2)));
        }
        let d = o - self.offset();
        next.log_weight = -0.5 * d.norm_squared() / sigma_o_ut.powi(2);
        next
    }

    /// The gyro's drift since the last window (`drift`: variance of the
    /// relative azimuth, rad²), as noise on v's direction.
    pub(super) fn predict(&mut self, drift: f64) {
        let v2 = self.field().norm_squared();
        let mut p_vv = self.p.fixed_view_mut::<2, 2>(V, V);
        p_vv += Matrix2::identity() * (v2 * drift);
    }

    /// The field predicted at gyro azimuth `g` and its Jacobian.
    fn jacobian(&self, g: f64) -> (Jacobian, Vector2<f64>) {
        let deformation = Matrix2::identity() + self.deformation();
        let r = rotation(g) * self.field();
        let predicted = deformation * r + self.offset();
        let mut j = Jacobian::zeros();
        j.fixed_view_mut::<2, 2>(0, V)
            .copy_from(&(deformation * rotation(g)));
        j.fixed_view_mut::<2, 2>(0, O).fill_diagonal(1.0);
        // ∂h/∂(ex, ey, exy) = [[r_x, 0, r_y], [0, r_y, r_x]].
        j.fixed_view_mut::<2, 3>(0, E)
            .copy_from(&SMatrix::<f64, 2, 3>::new(r.x, 0.0, r.y, 0.0, r.y, r.x));
        (j, predicted)
    }

    /// The window `h` at gyro azimuth `g` against this hypothesis (noise
    /// variance per axis `noise`); None when its covariance is singular.
    pub(super) fn window_innovation(
        &self,
        h: Vector2<f64>,
        g: f64,
        noise: f64,
    ) -> Option<WindowInnovation> {
        let (j, predicted) = self.jacobian(g);
        let s = j * self.p * j.transpose() + Matrix2::identity() * noise;
        let s_inv = s.try_inverse()?;
        let innovation = h - predicted;
        let det = s.determinant();
        (det > 0.0).then(|| WindowInnovation {
            j,
            s_inv,
            innovation,
            chi2: (innovation.transpose() * s_inv * innovation).x,
            log_det: det.ln(),
        })
    }

    /// The window's update, Joseph form.
    pub(super) fn correct(&mut self, w: &WindowInnovation, noise: f64) {
        let k = self.p * w.j.transpose() * w.s_inv;
        self.x += k * w.innovation;
        self.joseph(&(k * w.j), &(k * k.transpose() * noise));
    }

    /// `h` less the field this hypothesis fits at `g`.
    pub(super) fn residual(&self, h: Vector2<f64>, g: f64) -> Vector2<f64> {
        h - self.jacobian(g).1
    }

    /// An absolute magnetic azimuth of the unit at gyro azimuth `gyro_rad`
    /// as a course sees it, with its variance `r`: the direction of v less
    /// m. None when v is unknown.
    pub(super) fn azimuth_innovation(
        &self,
        gyro_rad: f64,
        azimuth_rad: f64,
        r: f64,
    ) -> Option<ScalarInnovation> {
        let v = self.field();
        let n2 = v.norm_squared();
        if !(n2 > 1.0) {
            return None;
        }
        // psi0 = atan2(-v_y, v_x); d psi0 = (v_y dv_x - v_x dv_y) / |v|^2.
        let predicted = (-v.y).atan2(v.x) - self.misalignment().0;
        let innovation = crate::angles::wrap_pi(azimuth_rad - gyro_rad - predicted);
        let mut j = along_v(Vector2::new(v.y, -v.x) / n2);
        j.fixed_columns_mut::<1>(M).fill(-1.0);
        Some(self.scalar(j, innovation, r))
    }

    fn scalar(&self, j: Row, innovation: f64, r: f64) -> ScalarInnovation {
        ScalarInnovation {
            j,
            innovation,
            s: (j * self.p * j.transpose()).x + r,
            r,
        }
    }

    /// A scalar update, Joseph form.
    pub(super) fn correct_scalar(&mut self, o: &ScalarInnovation) {
        let k = self.p * o.j.transpose() / o.s;
        self.x += k * o.innovation;
        self.joseph(&(k * o.j), &(k * k.transpose() * o.r));
    }

    /// P = (I − K·J)·P·(I − K·J)ᵀ + K·R·Kᵀ, kept symmetric.
    fn joseph(&mut self, kj: &Covariance, krk: &Covariance) {
        let a = Covariance::identity() - kj;
        let p = a * self.p * a.transpose() + krk;
        self.p = (p + p.transpose()) * 0.5;
    }

    /// v, the horizontal Earth field at gyro azimuth 0, µT.
    pub(super) fn field(&self) -> Vector2<f64> {
        self.x.fixed_rows::<2>(V).into_owned()
    }

    /// m and its 1-sigma, rad.
    pub(super) fn misalignment(&self) -> (f64, f64) {
        (
            self.x.fixed_rows::<1>(M).x,
            self.p.fixed_view::<1, 1>(M, M).x.max(0.0).sqrt(),
        )
    }

    /// o, the hard iron, µT.
    pub(super) fn offset(&self) -> Vector2<f64> {
        self.x.fixed_rows::<2>(O).into_owned()
    }

    fn deformation(&self) -> Matrix2<f64> {
        let e = self.x.fixed_rows::<3>(E);
        Matrix2::new(e.x, e.z, e.z, e.y)
    }

    fn inverse_deformation(&self) -> Matrix2<f64> {
        (Matrix2::identity() + self.deformation())
            .try_inverse()
            .unwrap_or_else(Matrix2::identity)
    }

    /// The calibrated field of `raw`: A·(h − o), A = (I + E)⁻¹.
    pub(super) fn calibrated(&self, raw: Horizontal) -> Vector2<f64> {
        self.inverse_deformation() * (Vector2::new(raw.hx_ut, raw.hy_ut) - self.offset())
    }

    /// The raw field whose calibrated field is `u`.
    pub(super) fn raw_of(&self, u: Vector2<f64>) -> Horizontal {
        let h = (Matrix2::identity() + self.deformation()) * u + self.offset();
        Horizontal {
            hx_ut: h.x,
            hy_ut: h.y,
        }
    }

    /// The calibration this hypothesis gives: eq. (1.6) with the cross
    /// term, Cal(h) = (I + E)⁻¹·(h − o).
    pub(super) fn calibration(&self) -> HorizontalCalibration {
        let a = self.inverse_deformation();
        let c = -(a * self.offset());
        HorizontalCalibration {
            x_sf: a.m11,
            y_sf: a.m22,
            x0_ut: c.x,
            y0_ut: c.y,
            xy: 0.5 * (a.m12 + a.m21),
        }
    }

    /// Magnetic azimuth of `raw` under this hypothesis and its 1-sigma, rad.
    pub(super) fn azimuth(&self, raw: Horizontal) -> (f64, f64) {
        let u = self.calibrated(raw);
        ((-u.y).atan2(u.x), self.sigma_at(&u))
    }

    /// σ(α) of the calibrated field `u` = A·(h − o): α = atan2(−u_y, u_x),
    /// dα = p·du with p = (u_y, −u_x)/|u|², du = −A·δo − A·δE·u.
    fn sigma_at(&self, u: &Vector2<f64>) -> f64 {
        let n2 = u.norm_squared();
        if !(n2 > 1.0) {
            return core::f64::consts::PI;
        }
        let p = Vector2::new(u.y, -u.x) / n2;
        let pa = -(p.transpose() * self.inverse_deformation());
        let de = |du: Vector2<f64>| (pa * du).x;
        let j = SMatrix::<f64, 1, 5>::from_row_slice(&[
            pa.x,
            pa.y,
            de(Vector2::new(u.x, 0.0)),
            de(Vector2::new(0.0, u.y)),
            de(Vector2::new(u.y, u.x)),
        ]);
        let sub = self.p.fixed_view::<5, 5>(O, O);
        (j * sub * j.transpose())
            .x
            .max(0.0)
            .sqrt()
            .min(core::f64::consts::PI)
    }
}

/// A 1×8 Jacobian with `d` in its v columns.
fn along_v(d: Vector2<f64>) -> Row {
    let mut j = Row::zeros();
    j.fixed_view_mut::<1, 2>(0, V).copy_from(&d.transpose());
    j
}

/// R(g) of the model.
fn rotation(g: f64) -> Matrix2<f64> {
    let (s, c) = g.sin_cos();
    Matrix2::new(c, s, -s, c)
}

fn matrix(c: &HorizontalCalibration) -> Matrix2<f64> {
    Matrix2::new(c.x_sf, c.xy, c.xy, c.y_sf)
}

fn offsets(c: &HorizontalCalibration) -> Vector2<f64> {
    Vector2::new(c.x0_ut, c.y0_ut)
}
