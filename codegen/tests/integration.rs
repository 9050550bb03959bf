//! codegen's integration tests, one module per subject, in one test binary
//! (one link instead of four): run one subject with
//! `cargo test --release -p codegen --test integration SUBJECT::`.

mod algebra;
mod equations;
mod lowering;
mod oracle;
mod snapshots;
