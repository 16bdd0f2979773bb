//! The heading estimator on the simulator's walks, fed as the pipeline's
//! stages feed it (their conversions), without the processes.

use pns_acquisition::convert as acquisition_convert;
use pns_acquisition_core::sample::RawSample;
use pns_heading::convert as heading_convert;
use pns_heading_core::{HeadingEstimator, HeadingSettings, HeadingUpdate};
use pns_sim::Simulator;

/// An estimator for `sim`'s walk: its declination, and the Earth's field
/// where it is (as the World Magnetic Model gives it).
pub fn estimator_for(sim: &Simulator, heading: HeadingSettings) -> HeadingEstimator {
    let mut settings = heading;
    if let Some(d) = sim.metadata().declination_deg {
        settings.declination_deg = d;
    }
    let [n, e, d] = sim.sensor_truth().earth_field_ned_ut;
    let horizontal = n.hypot(e);
    let mut estimator = HeadingEstimator::new(settings).expect("valid heading settings");
    estimator.set_expected_field(horizontal.hypot(d), d.atan2(horizontal).to_degrees());
    estimator
}

/// One sample and its GNSS fix, if any, as the stages hand them over.
pub fn feed(estimator: &mut HeadingEstimator, s: &RawSample) -> HeadingUpdate {
    if let Some(fix) = &s.gnss {
        heading_convert::feed_gnss(estimator, &acquisition_convert::gnss(s.t_ns, fix));
    }
    estimator.update(&heading_convert::imu_input(&acquisition_convert::imu(
        s, false,
    )))
}
