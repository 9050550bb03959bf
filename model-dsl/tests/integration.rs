//! model-dsl's integration tests, one module per subject, in one test binary
//! (one link instead of three): run one subject with
//! `cargo test --release -p model-dsl --test integration SUBJECT::`.

mod common;
mod diagnostics;
mod fuzz;
mod hostile;
