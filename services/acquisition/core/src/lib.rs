//! Sensor sources for PNS, as pure code: the sample types, CSV v1
//! recordings, the decoding of live sensor data (Linux IIO scans, NMEA
//! sentences, gpsd reports), the Earth's field model and the plausibility
//! checks that turn a bad reading into a status bit. No IPC, no clocks, no
//! files: readers take `std::io` streams or byte slices, and time is data.
//! The walk simulator is its own crate (`pns-sim`) on top of this one.

pub mod checks;
pub mod csv_v1;
pub mod geomag;
pub mod gpsd;
pub mod iio;
pub mod nmea;
pub mod sample;

pub use sample::{GnssFix, Metadata, RawSample};
