//! The built-in walk simulator.
