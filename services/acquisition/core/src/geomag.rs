//! The Earth's magnetic field where a walk is, from the World Magnetic
//! Model: the declination a recording lacks, and the magnitude the
//! disturbance detection compares the measured field with.

use world_magnetic_model::GeomagneticField;
use world_magnetic_model::time::{Date, Month};
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::microtesla;

/// The main field at a place and date.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthField {
    /// Declination, degrees east.
    pub declination_deg: f64,
    /// Inclination (dip), degrees, positive down.
    pub inclination_deg: f64,
    /// Total intensity, µT.
    pub intensity_ut: f64,
}

/// A calendar date (the model's epoch is decimal years).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalendarDate {
    /// Year.
    pub year: i32,
    /// Month, 1..=12.
    pub month: u8,
    /// Day of the month.
    pub day: u8,
}

impl CalendarDate {
    /// Parses `YYYY-MM-DD`.
    pub fn parse(text: &str) -> Option<Self> {
        let mut parts = text.trim().splitn(3, '-');
        let year = parts.next()?.parse().ok()?;
        let month = parts.next()?.parse().ok()?;
        let day = parts.next()?.parse().ok()?;
        Some(Self { year, month, day })
    }
}

/// The World Magnetic Model at latitude/longitude (degrees), height (m,
/// WGS84) and date; None outside the model's validity (dates, heights).
pub fn earth_field(
    lat_deg: f64,
    lon_deg: f64,
    alt_m: f64,
    date: CalendarDate,
) -> Option<EarthField> {
    let month = Month::try_from(date.month).ok()?;
    let date = Date::from_calendar_date(date.year, month, date.day).ok()?;
    let field = GeomagneticField::new(
        Length::new::<meter>(alt_m as f32),
        Angle::new::<degree>(lat_deg as f32),
        Angle::new::<degree>(lon_deg as f32),
        date,
    )
    .ok()?;
    Some(EarthField {
        declination_deg: f64::from(field.declination().get::<degree>()),
        inclination_deg: f64::from(field.inclination().get::<degree>()),
        intensity_ut: f64::from(field.f().get::<microtesla>()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lausanne_has_a_mid_latitude_field() {
        let f = earth_field(
            46.52,
            6.57,
            400.0,
            CalendarDate::parse("2026-01-01").unwrap(),
        )
        .unwrap();
        assert!((f.declination_deg - 3.0).abs() < 1.5, "{f:?}");
        assert!((f.inclination_deg - 63.3).abs() < 1.0, "{f:?}");
        assert!((f.intensity_ut - 47.8).abs() < 1.0, "{f:?}");
    }

    #[test]
    fn outside_the_model_gives_nothing() {
        assert!(
            earth_field(
                46.5,
                6.5,
                400.0,
                CalendarDate {
                    year: 1900,
                    month: 1,
                    day: 1
                }
            )
            .is_none()
        );
        assert!(CalendarDate::parse("2026-13").is_none());
    }
}
