//! The simulation runtime, for any model that implements the `System` trait:
//! integrators with dense output and event location, muscle torque
//! generators, driven runs with constraint-variant switching, recorded time
//! series, and the optimisers. Nothing here is about golf: a scenario (the
//! `gsim-golf` crate) or any other caller says which outputs, locks and
//! actuators matter, by name.

pub mod constraints;
pub mod controls;
pub mod drive;
pub mod eval;
pub mod files;
pub mod integrate;
pub mod muscle;
pub mod optimize;
pub mod record;
pub mod simulate;
pub mod state;

pub use gsim_system as system;
