//! The resume file: what the supervisor hands a process it restarts, so the
//! new instance carries on where the dead one was (`pns service ...
//! --resume FILE`). TOML, so that an operator can read what was resumed.

use serde::{Deserialize, Serialize};
use std::path::Path;

pub use pns_heading_core::ResumeState as HeadingResume;
pub use pns_navigation_core::NavResume;

/// Heading fusion's resume state as heartbeats carry it.
pub fn heading_to_wire(r: &HeadingResume) -> pns_msgs::ResumeState {
    use pns_msgs::resume_valid;
    let mut wire = pns_msgs::ResumeState::default();
    if let Some((bias, sigma)) = r.gyro_bias_radps {
        wire.valid |= resume_valid::GYRO_BIAS;
        wire.gyro_bias_radps = bias;
        wire.gyro_bias_sigma_radps = sigma;
    }
    if let Some(c) = r.calibration {
        wire.valid |= resume_valid::CALIBRATION;
        wire.cal_x_sf = c.x_sf;
        wire.cal_y_sf = c.y_sf;
        wire.cal_xy = c.xy;
        wire.cal_x0_ut = c.x0_ut;
        wire.cal_y0_ut = c.y0_ut;
    }
    wire
}

/// Heading fusion's resume state from a heartbeat's.
pub fn heading_from_wire(wire: &pns_msgs::ResumeState) -> HeadingResume {
    use pns_msgs::resume_valid;
    HeadingResume {
        gyro_bias_radps: (wire.valid & resume_valid::GYRO_BIAS != 0)
            .then_some((wire.gyro_bias_radps, wire.gyro_bias_sigma_radps)),
        calibration: (wire.valid & resume_valid::CALIBRATION != 0).then_some(
            pns_heading_core::HorizontalCalibration {
                x_sf: wire.cal_x_sf,
                y_sf: wire.cal_y_sf,
                xy: wire.cal_xy,
                x0_ut: wire.cal_x0_ut,
                y0_ut: wire.cal_y0_ut,
            },
        ),
    }
}

/// Everything a restarted process resumes from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resume {
    /// The predecessor published everything up to this sensor time, ns
    /// (acquisition continues after it).
    pub after_sensor_ns: Option<u64>,
    /// The predecessor took its main input up to this sequence number
    /// (what the successor misses from there is counted as lost).
    pub after_input_seq: Option<u64>,
    /// Heading fusion's state.
    pub heading: Option<HeadingResume>,
    /// Navigation's solution.
    pub navigation: Option<NavResume>,
}

impl Resume {
    /// Writes `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = toml::to_string(self).map_err(std::io::Error::other)?;
        crate::output::write(path, text).map_err(|e| annotate(path, e))
    }

    /// Reads `path`.
    pub fn read(path: &Path) -> std::io::Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| annotate(path, e))?;
        toml::from_str(&text).map_err(|e| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: {e}", path.display()),
            )
        })
    }
}

fn annotate(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_resume_file_round_trips() {
        let dir = std::env::temp_dir().join(format!("pns-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("heading.resume.toml");
        let resume = Resume {
            after_sensor_ns: Some(12_340_000_000),
            after_input_seq: Some(1234),
            heading: Some(HeadingResume {
                gyro_bias_radps: Some((0.001, 0.0002)),
                calibration: Some(pns_heading_core::HorizontalCalibration {
                    x_sf: 1.01,
                    y_sf: 0.99,
                    xy: 0.002,
                    x0_ut: 3.5,
                    y0_ut: -2.25,
                }),
            }),
            navigation: Some(NavResume {
                t_ns: 12_000_000_000,
                east_m: 10.5,
                north_m: -3.25,
                up_m: 0.5,
                sigma_east_m: 1.5,
                sigma_north_m: 1.25,
                distance_m: 20.0,
                steps: 27,
                step_scale: (1.02, 0.03),
            }),
        };
        resume.write(&path).unwrap();
        assert_eq!(Resume::read(&path).unwrap(), resume);
        let heading = resume.heading.unwrap();
        assert_eq!(heading_from_wire(&heading_to_wire(&heading)), heading);
        std::fs::write(&path, "after_sensor_ns = \"soon\"").unwrap();
        let err = Resume::read(&path).unwrap_err().to_string();
        assert!(err.contains("heading.resume.toml"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
