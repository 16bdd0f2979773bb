//! The team's view, without the network: what a unit's bridge publishes
//! under which Zenoh key, in which encoding and how often, and the command
//! post's table of units built from what arrives. No Zenoh, no clocks:
//! time comes in as data (ns of any monotonic clock), so the judgements
//! (a unit lost, offline) are tested here and the network code stays thin.

pub mod encoding;
pub mod keys;
pub mod settings;
pub mod table;
pub mod throttle;

pub use encoding::WireEncoding;
pub use keys::{FleetTopic, UnitId};
pub use settings::{BridgeSettings, FleetSettings, LinkSettings, RouterSettings};
pub use table::{Fleet, Presence, Row};
pub use throttle::Throttle;
