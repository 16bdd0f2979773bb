//! The heading-fusion service: a thin shell around `pns-heading-core`.
//! [`HeadingStage`] is transport-free; [`run`] wires it to iceoryx2.

pub mod convert;
mod drive;
mod run;
mod stage;

pub use drive::RunError;
pub use drive::{HeadingDriver, HeadingPorts};
pub use run::{RunOptions, run};
pub use stage::{HeadingOutputs, HeadingStage};
