//! Dataset tools of the `pns` command line, kept out of the runtime: no
//! service links this crate.
//!
//! - [`import`] turns logs other tools wrote into CSV v1 (`pns import`);
//! - [`truth_eval`] scores a `track.csv` against the ground truth of a
//!   dataset or of `pns sim` (`pns eval`).
//!
//! The runtime's own file contracts (track.csv, summary.json, .pnsrec...)
//! stay in `pns-formats`.

pub mod import;
pub mod truth_eval;
