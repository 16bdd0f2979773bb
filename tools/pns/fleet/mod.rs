//! The team's link over Zenoh: `pns bridge` puts a unit's `nav`, `health`
//! and a decimated `heading` on it, `pns fleet` is the command post that
//! shows every unit. What is sent when, and how a unit is judged, is
//! `pns-fleet` (pure); this is the network around it (docs/fleet.md).
//! `pns router` routes for a team in client mode.

pub mod bridge;
pub mod command_post;
mod link;
pub mod router;

pub use link::EndpointArgs;
