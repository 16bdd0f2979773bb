//! The acquisition service: a thin shell that reads a sensor source
//! (simulator, CSV v1 recording, `.pnsrec` recording, live IIO sensors and
//! GNSS) and publishes `session`, `imu`, `baro` and `gnss`.
//!
//! [`AcquisitionStage`] is transport-free (it turns source rows into wire
//! samples); [`run`] wires it to iceoryx2, the in-process pipeline to
//! crossbeam channels.

pub mod convert;
mod drive;
pub mod live;
pub mod recording;
mod run;
mod source;
mod stage;

pub use drive::{AcquisitionDriver, AcquisitionPorts};
pub use drive::{RunError, Speed};
pub use recording::{RecordingError, is_recording_file};
pub use run::{RunOptions, run};
pub use source::{InputFile, InputFileError, SourceSpec, SourceSpecError, check_input_file};
pub use stage::{AcquisitionError, AcquisitionStage, Pull, SourceRow};
