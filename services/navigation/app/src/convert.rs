//! Wire samples to core types and back: the one place navigation maps
//! `pns-msgs` onto `pns-navigation-core`.

use pns_msgs::{Header, Nav, Session, Step, heading_flags, heading_mode, nav_flags};
use pns_navigation_core::geodesy::Reference;
use pns_navigation_core::{AzimuthMode, NavState, StepInput};

/// The reference point of a session, when it has one.
pub fn reference(s: &Session) -> Option<Reference> {
    let r = Reference {
        lat_deg: s.reference_lat_deg,
        lon_deg: s.reference_lon_deg,
        alt_m: if s.reference_alt_m.is_finite() {
            s.reference_alt_m
        } else {
            0.0
        },
    };
    (r.lat_deg.is_finite() && r.lon_deg.is_finite()).then_some(r)
}

fn azimuth_mode(mode: u32) -> AzimuthMode {
    match mode {
        heading_mode::COMPASS => AzimuthMode::Compass,
        heading_mode::GYRO_BRIDGE => AzimuthMode::GyroBridge,
        heading_mode::GNSS => AzimuthMode::Gnss,
        _ => AzimuthMode::Initialising,
    }
}

/// Wire code of an azimuth mode.
pub fn mode(m: AzimuthMode) -> u32 {
    match m {
        AzimuthMode::Initialising => heading_mode::INITIALISING,
        AzimuthMode::Compass => heading_mode::COMPASS,
        AzimuthMode::GyroBridge => heading_mode::GYRO_BRIDGE,
        AzimuthMode::Gnss => heading_mode::GNSS,
    }
}

/// The core's view of a step.
pub fn step_input(s: &Step) -> StepInput {
    StepInput {
        t_ns: s.header.sensor_time_ns,
        duration_s: s.duration_s,
        acc_variance_m2ps4: s.acc_variance_m2ps4,
        azimuth_rad: s.azimuth_rad,
        sigma_azimuth_rad: s.sigma_azimuth_rad,
        redundancy_pct: s.redundancy_pct,
        mode: azimuth_mode(s.mode),
        disturbed: s.flags & heading_flags::DISTURBED != 0,
        on_spot: s.flags & heading_flags::TURNING_ON_SPOT != 0,
    }
}

/// A `nav` sample for the state after a step; `from` is the step's header.
pub fn nav(s: &NavState, from: &Header, health_flags: u32) -> Nav {
    let flags = [
        (s.latlon_valid, nav_flags::LATLON_VALID),
        (s.disturbed, nav_flags::DISTURBED),
    ]
    .iter()
    .filter(|(set, _)| *set)
    .fold(0, |bits, (_, bit)| bits | bit);
    Nav {
        header: Header {
            sensor_time_ns: from.sensor_time_ns,
            origin_ns: from.origin_ns,
            ..Header::default()
        },
        steps: s.steps,
        east_m: s.east_m,
        north_m: s.north_m,
        up_m: s.up_m,
        lat_deg: s.lat_deg,
        lon_deg: s.lon_deg,
        alt_m: s.alt_m,
        sigma_east_m: s.sigma_east_m,
        sigma_north_m: s.sigma_north_m,
        sigma_up_m: s.sigma_up_m,
        distance_m: s.distance_m,
        azimuth_rad: s.azimuth_rad,
        sigma_azimuth_rad: s.sigma_azimuth_rad,
        step_length_m: s.step_length_m,
        redundancy_pct: s.redundancy_pct,
        reliability_plan_pct: s.reliability_plan_pct,
        reliability_alt_pct: s.reliability_alt_pct,
        external_reliability_m: s.external_reliability_m,
        mode: mode(s.mode),
        flags,
        health_flags,
        reserved: 0,
    }
}
