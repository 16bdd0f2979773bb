//! Sensor sources for PNS, as pure code: the walk simulator, CSV v1
//! recordings and the plausibility checks that turn a bad reading into a
//! status bit. No IPC, no clocks, no files: readers take `std::io` streams
//! and time is data.

pub mod checks;
pub mod csv_v1;
pub mod geomag;
pub mod sample;
pub mod sim;

pub use sample::{GnssFix, Metadata, RawSample};
