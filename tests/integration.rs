//! The integration tests of the whole pipeline, one module per subject, in
//! one test binary (see `Cargo.toml`): run one subject with
//! `cargo test --release -p gsim-tests --test integration SUBJECT::`.

mod architecture;
mod backends;
mod closed_loops;
mod docs;
mod limits;
mod metrics;
mod physics;
mod pipeline;
mod replay;
mod swing;
