//! The device's axes turned into the body frame FRD (x forward, y right,
//! z down): `frd = device_to_frd · device`, one 3×3 matrix for every
//! vector sensor of a recording.

/// Why an axis mapping is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AxisMapError {
    /// The text is neither `-z,x,-y` nor three rows of three numbers.
    #[error(
        "axis mapping {0:?}: expected three signed device axes (e.g. \"-z,x,-y\": FRD x = -device z, ...) or a 3×3 matrix \"r00,r01,r02;r10,r11,r12;r20,r21,r22\""
    )]
    Syntax(String),
    /// The matrix is not a rotation: a mirror (determinant -1) would turn
    /// clockwise azimuths anticlockwise.
    #[error(
        "axis mapping {0:?} is not a rotation (rows must be orthonormal with determinant +1; a mirror turns azimuths the wrong way)"
    )]
    NotRotation(String),
}

/// `frd = matrix · device`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    /// Row `i` gives FRD axis `i` in device coordinates.
    pub device_to_frd: [[f64; 3]; 3],
}

impl Default for AxisMap {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl AxisMap {
    /// The device is already FRD.
    pub const IDENTITY: AxisMap = AxisMap {
        device_to_frd: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// A checked matrix.
    pub fn from_matrix(device_to_frd: [[f64; 3]; 3]) -> Result<Self, AxisMapError> {
        let m = device_to_frd;
        let text = format!("{m:?}");
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let [r0, r1, r2] = &m;
        let orthonormal = [
            (dot(r0, r0), 1.0),
            (dot(r1, r1), 1.0),
            (dot(r2, r2), 1.0),
            (dot(r0, r1), 0.0),
            (dot(r0, r2), 0.0),
            (dot(r1, r2), 0.0),
        ]
        .iter()
        .all(|(v, want)| (v - want).abs() < 1e-3);
        let cross = [
            r0[1] * r1[2] - r0[2] * r1[1],
            r0[2] * r1[0] - r0[0] * r1[2],
            r0[0] * r1[1] - r0[1] * r1[0],
        ];
        let det = dot(&cross, r2);
        if orthonormal && (det - 1.0).abs() < 1e-3 {
            Ok(Self { device_to_frd: m })
        } else {
            Err(AxisMapError::NotRotation(text))
        }
    }

    /// Parses `-z,x,-y` (FRD x, y, z as signed device axes) or a matrix
    /// `r00,r01,r02;r10,r11,r12;r20,r21,r22`.
    pub fn parse(text: &str) -> Result<Self, AxisMapError> {
        let syntax = || AxisMapError::Syntax(text.to_owned());
        let compact: String = text.chars().filter(|c| !c.is_whitespace()).collect();
        if compact.contains(';') {
            let mut m = [[0.0; 3]; 3];
            let rows: Vec<&str> = compact.split(';').collect();
            if rows.len() != 3 {
                return Err(syntax());
            }
            for (row, out) in rows.iter().zip(m.iter_mut()) {
                let values: Vec<f64> = row
                    .split(',')
                    .map(|v| v.parse::<f64>().map_err(|_| syntax()))
                    .collect::<Result<_, _>>()?;
                if values.len() != 3 {
                    return Err(syntax());
                }
                out.copy_from_slice(&values);
            }
            return Self::from_matrix(m);
        }
        let axes: Vec<&str> = compact.split(',').collect();
        if axes.len() != 3 {
            return Err(syntax());
        }
        let mut m = [[0.0; 3]; 3];
        for (axis, row) in axes.iter().zip(m.iter_mut()) {
            let (sign, name) = match axis.strip_prefix('-') {
                Some(rest) => (-1.0, rest),
                None => (1.0, axis.strip_prefix('+').unwrap_or(axis)),
            };
            let column = match name.to_ascii_lowercase().as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                _ => return Err(syntax()),
            };
            if let Some(cell) = row.get_mut(column) {
                *cell = sign;
            }
        }
        Self::from_matrix(m)
    }

    /// A device vector in FRD.
    pub fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.device_to_frd;
        let row = |r: &[f64; 3]| r[0] * v[0] + r[1] * v[1] + r[2] * v[2];
        [row(&m[0]), row(&m[1]), row(&m[2])]
    }

    /// The matrix as text, for the output's metadata.
    pub fn describe(&self) -> String {
        let rows: Vec<String> = self
            .device_to_frd
            .iter()
            .map(|r| {
                r.iter()
                    .map(|v| format!("{}", v + 0.0))
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect();
        rows.join(";")
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    #[test]
    fn signed_axes_and_matrix_agree() {
        let a = AxisMap::parse("-z, x, -y").unwrap();
        let b = AxisMap::parse("0,0,-1; 1,0,0; 0,-1,0").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.apply([1.0, 2.0, 3.0]), [-3.0, 1.0, -2.0]);
        assert_eq!(a.describe(), "0,0,-1;1,0,0;0,-1,0");
        assert_eq!(AxisMap::parse(&a.describe()).unwrap(), a);
    }

    #[test]
    fn mirrors_and_nonsense_are_refused() {
        for mirror in ["x,y,-z", "x,x,z"] {
            let e = AxisMap::parse(mirror);
            assert!(matches!(e, Err(AxisMapError::NotRotation(_))), "{mirror}");
        }
        for nonsense in ["x,y", "x,y,w"] {
            let e = AxisMap::parse(nonsense);
            assert!(matches!(e, Err(AxisMapError::Syntax(_))), "{nonsense}");
        }
        assert!(AxisMap::parse("1,0,0;0,1,0").is_err());
    }
}
