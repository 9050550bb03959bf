//! Symbolic multibody dynamics for `.gmodel` models.
//!
//! Pipeline: [`model_dsl::Model`] → kinematics and Kane's equations over a
//! hash-consed expression DAG ([`expr`]) → one set of equations per constraint
//! variant → a CSE'd straight-line [`tape`] → the interpreter ([`interp`]) or
//! the Rust emitter.

pub mod diff;
pub mod error;
pub mod expr;
pub mod kane;
pub mod kin;
pub mod program;
pub mod progress;
pub mod variants;
pub mod vector;
pub mod equations;
pub mod interp;
pub mod tape;

pub use equations::{Equations, Layout, VariantTapes, derive};
pub use interp::Interpreter;
pub use error::DeriveError;
pub mod emit;
pub mod generate;

pub use generate::{GenerateError, Generated, build_rs, generate};
