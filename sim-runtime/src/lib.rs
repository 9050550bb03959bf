//! The simulation runtime: integrators with dense output and event location,
//! muscle torque generators, constraint-variant switching, swing metrics and
//! optimisers, for any model that implements the `System` trait.

pub mod integrate;
pub mod metrics;
pub mod muscle;
pub mod objective;
pub mod optimize;
pub mod replay;
pub mod report;
pub mod scenario;
pub mod swing;

pub use gsim_system as system;
