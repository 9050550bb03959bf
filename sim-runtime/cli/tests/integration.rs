//! gsim's integration tests, one module per subject, in one test binary
//! (one link instead of three): run one subject with
//! `cargo test --release -p gsim --test integration SUBJECT::`.

mod common;
mod bad_input;
mod cli;
mod own_model;
