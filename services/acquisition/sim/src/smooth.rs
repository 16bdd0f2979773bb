//! Smooth building blocks: every motion of the simulator is made of these,
//! so positions, velocities, accelerations and attitudes are continuous and
//! have exact derivatives.

/// Value, first and second derivative of a scalar function.
pub(crate) type Jet = [f64; 3];

/// Quintic smoothstep S(u) = 10u³ − 15u⁴ + 6u⁵ on [0, 1] (clamped outside),
/// with S' and S''. C2 at both ends.
pub(crate) fn smoothstep5(u: f64) -> Jet {
    if u <= 0.0 {
        return [0.0, 0.0, 0.0];
    }
    if u >= 1.0 {
        return [1.0, 0.0, 0.0];
    }
    let u2 = u * u;
    let u3 = u2 * u;
    [
        u3 * (10.0 + u * (-15.0 + 6.0 * u)),
        30.0 * u2 * (1.0 - u) * (1.0 - u),
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    ]
}

/// A plateau profile over `[0, len]` with raised-cosine ramps of length
/// `ramp` at both ends (`0 < ramp <= len / 2`), normalised to unit plateau.
/// Returns (∫₀ˣ p, p(x), p'(x)). The full integral is `len - ramp`.
/// p and p' vanish at both ends, so a curvature (or slope, or turn rate)
/// shaped like this is C1.
pub(crate) fn plateau(x: f64, len: f64, ramp: f64) -> Jet {
    let total = len - ramp;
    if x <= 0.0 {
        return [0.0, 0.0, 0.0];
    }
    if x >= len {
        return [total, 0.0, 0.0];
    }
    let up = |x: f64| -> Jet {
        let w = std::f64::consts::PI / ramp;
        [
            0.5 * x - 0.5 * (w * x).sin() / w,
            0.5 * (1.0 - (w * x).cos()),
            0.5 * w * (w * x).sin(),
        ]
    };
    if x < ramp {
        up(x)
    } else if x > len - ramp {
        let [int, p, dp] = up(len - x);
        [total - int, p, -dp]
    } else {
        [0.5 * ramp + (x - ramp), 1.0, 0.0]
    }
}

/// One node of a C2 piecewise-quintic (Hermite) curve: time, value, first
/// and second derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Node {
    pub t: f64,
    pub value: f64,
    pub d1: f64,
    pub d2: f64,
}

/// Evaluates the quintic Hermite piece between `a` and `b` at `t`
/// (`a.t <= t <= b.t`, `a.t < b.t`).
pub(crate) fn hermite5(a: &Node, b: &Node, t: f64) -> Jet {
    let h = b.t - a.t;
    let u = ((t - a.t) / h).clamp(0.0, 1.0);
    let dp = b.value - a.value;
    let v0 = a.d1 * h;
    let v1 = b.d1 * h;
    let a0 = a.d2 * h * h;
    let a1 = b.d2 * h * h;
    let c2 = 0.5 * a0;
    let c3 = 10.0 * dp - 6.0 * v0 - 4.0 * v1 - 0.5 * (3.0 * a0 - a1);
    let c4 = -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 0.5 * (3.0 * a0 - 2.0 * a1);
    let c5 = 6.0 * dp - 3.0 * v0 - 3.0 * v1 - 0.5 * (a0 - a1);
    let p = a.value + u * (v0 + u * (c2 + u * (c3 + u * (c4 + u * c5))));
    let d = v0 + u * (2.0 * c2 + u * (3.0 * c3 + u * (4.0 * c4 + u * 5.0 * c5)));
    let dd = 2.0 * c2 + u * (6.0 * c3 + u * (12.0 * c4 + u * 20.0 * c5));
    [p, d / h, dd / (h * h)]
}

/// Evaluates a piecewise-quintic curve through `nodes` (sorted by time) at
/// `t`; outside the nodes it holds the end value with zero derivatives.
pub(crate) fn curve(nodes: &[Node], t: f64) -> Jet {
    let Some(first) = nodes.first() else {
        return [0.0, 0.0, 0.0];
    };
    if t <= first.t {
        return [first.value, 0.0, 0.0];
    }
    let i = nodes.partition_point(|n| n.t <= t);
    match (nodes.get(i.wrapping_sub(1)), nodes.get(i)) {
        (Some(a), Some(b)) => hermite5(a, b, t),
        (Some(last), None) => [last.value, 0.0, 0.0],
        _ => [first.value, 0.0, 0.0],
    }
}

/// Wraps degrees to [0, 360).
pub(crate) fn wrap_deg(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w >= 360.0 { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn plateau_integral_and_derivatives_agree_with_finite_differences() {
        let (len, ramp) = (10.0, 3.0);
        let h = 1e-5;
        for i in 1..200 {
            let x = f64::from(i) * 0.05;
            let [int, p, dp] = plateau(x, len, ramp);
            let [int_p, p_p, _] = plateau(x + h, len, ramp);
            let [int_m, p_m, _] = plateau(x - h, len, ramp);
            assert_abs_diff_eq!((int_p - int_m) / (2.0 * h), p, epsilon = 1e-8);
            assert_abs_diff_eq!((p_p - p_m) / (2.0 * h), dp, epsilon = 1e-5);
            assert!(int >= 0.0 && int <= len - ramp + 1e-12);
        }
        assert_abs_diff_eq!(plateau(len, len, ramp)[0], len - ramp);
        assert_abs_diff_eq!(plateau(5.0, 10.0, 5.0)[1], 1.0, epsilon = 1e-12);
    }

    #[test]
    fn hermite_matches_its_end_conditions() {
        let a = Node {
            t: 1.0,
            value: 2.0,
            d1: 0.5,
            d2: -0.3,
        };
        let b = Node {
            t: 1.7,
            value: 2.9,
            d1: 1.1,
            d2: 0.8,
        };
        let ja = hermite5(&a, &b, a.t);
        let jb = hermite5(&a, &b, b.t);
        assert_abs_diff_eq!(ja[0], a.value, epsilon = 1e-12);
        assert_abs_diff_eq!(ja[1], a.d1, epsilon = 1e-12);
        assert_abs_diff_eq!(ja[2], a.d2, epsilon = 1e-9);
        assert_abs_diff_eq!(jb[0], b.value, epsilon = 1e-12);
        assert_abs_diff_eq!(jb[1], b.d1, epsilon = 1e-12);
        assert_abs_diff_eq!(jb[2], b.d2, epsilon = 1e-9);
        let h = 1e-6;
        let t = 1.3;
        let jp = hermite5(&a, &b, t + h);
        let jm = hermite5(&a, &b, t - h);
        let j = hermite5(&a, &b, t);
        assert_abs_diff_eq!((jp[0] - jm[0]) / (2.0 * h), j[1], epsilon = 1e-7);
        assert_abs_diff_eq!((jp[1] - jm[1]) / (2.0 * h), j[2], epsilon = 1e-6);
    }

    #[test]
    fn smoothstep_is_c2() {
        let h = 1e-6;
        for i in 1..100 {
            let u = f64::from(i) * 0.01;
            let j = smoothstep5(u);
            let jp = smoothstep5(u + h);
            let jm = smoothstep5(u - h);
            assert_abs_diff_eq!((jp[0] - jm[0]) / (2.0 * h), j[1], epsilon = 1e-7);
            assert_abs_diff_eq!((jp[1] - jm[1]) / (2.0 * h), j[2], epsilon = 1e-6);
        }
    }

    #[test]
    fn wrap_is_in_range() {
        assert_abs_diff_eq!(wrap_deg(-1e-20), 0.0);
        assert_abs_diff_eq!(wrap_deg(725.0), 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(wrap_deg(-90.0), 270.0);
    }
}
