//! Sensor sources for PNS, as pure code: the walk simulator, CSV v1
//! recordings, the decoding of live sensor data (Linux IIO scans, NMEA
//! sentences, gpsd reports) and the plausibility checks that turn a bad
//! reading into a status bit. No IPC, no clocks, no files: readers take
//! `std::io` streams or byte slices, and time is data.

pub mod checks;
pub mod csv_v1;
pub mod geomag;
pub mod gpsd;
pub mod iio;
pub mod nmea;
pub mod sample;
pub mod sim;

pub use sample::{GnssFix, Metadata, RawSample};
