//! The transport-free heading stage.

use crate::convert;
use pns_heading_core::{HeadingEstimator, HeadingSettings, SettingsError};
use pns_msgs::{CalibrationReport, Gnss, Heading, Imu, Session, Step};
use std::collections::VecDeque;

/// GNSS fixes waiting for the imu stream to reach their time.
const GNSS_PENDING: usize = 64;

/// What one imu sample produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingOutputs {
    /// The heading for the sample.
    pub heading: Heading,
    /// A step confirmed by the sample.
    pub step: Option<Step>,
}

/// Heading fusion on wire samples. Inputs must arrive in the order the
/// acquisition published them (a fix before the imu sample of its row);
/// the stage then processes everything in sensor-time order, so that the
/// result does not depend on the transport.
pub struct HeadingStage {
    estimator: HeadingEstimator,
    gnss: VecDeque<Gnss>,
    gnss_overflow: u64,
    calibration: CalibrationReport,
}

impl HeadingStage {
    /// A stage with `settings`.
    pub fn new(settings: HeadingSettings) -> Result<Self, SettingsError> {
        Ok(Self {
            estimator: HeadingEstimator::new(settings)?,
            gnss: VecDeque::with_capacity(GNSS_PENDING),
            gnss_overflow: 0,
            calibration: CalibrationReport::default(),
        })
    }

    /// The core estimator (for telemetry and tests).
    pub fn estimator(&self) -> &HeadingEstimator {
        &self.estimator
    }

    /// Carries on from a predecessor's state (a restart).
    pub fn resume(&mut self, state: &pns_heading_core::ResumeState) {
        self.estimator.resume(state);
    }

    /// The estimator's resume state in wire form (sent in heartbeats).
    pub fn resume_wire(&self) -> pns_msgs::ResumeState {
        pns_formats::heading_to_wire(&self.estimator.resume_state())
    }

    /// The compass calibration of the last heading sample (sent in
    /// heartbeats: the run's last one goes into `summary.json`).
    pub fn calibration(&self) -> CalibrationReport {
        self.calibration
    }

    /// Fixes that arrived faster than the imu stream could consume them.
    pub fn gnss_overflow(&self) -> u64 {
        self.gnss_overflow
    }

    /// The source's description: its declination wins over the
    /// configuration, and the expected field feeds the disturbance test.
    pub fn on_session(&mut self, session: &Session) {
        self.estimator.set_declination_deg(session.declination_deg);
        self.estimator
            .set_expected_field(session.expected_field_ut, session.expected_inclination_deg);
    }

    /// A GNSS fix; used once the imu stream reaches its time.
    pub fn on_gnss(&mut self, gnss: &Gnss) {
        if self.gnss.len() == GNSS_PENDING {
            self.gnss.pop_front();
            self.gnss_overflow += 1;
        }
        self.gnss.push_back(*gnss);
    }

    /// One imu sample.
    pub fn on_imu(&mut self, imu: &Imu) -> HeadingOutputs {
        let t = imu.header.sensor_time_ns;
        while self
            .gnss
            .front()
            .is_some_and(|g| g.header.sensor_time_ns <= t)
        {
            let Some(fix) = self.gnss.pop_front() else {
                break;
            };
            convert::feed_gnss(&mut self.estimator, &fix);
        }
        let update = self.estimator.update(&convert::imu_input(imu));
        let heading = convert::heading(&update.heading, &imu.header);
        self.calibration = heading.calibration();
        HeadingOutputs {
            heading,
            step: update.step.map(|s| convert::step(&s, &imu.header)),
        }
    }
}
