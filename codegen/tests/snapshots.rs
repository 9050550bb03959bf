//! Golden files: the generated Rust for a small model and the `check` summary
//! of the reference model. A change to either is deliberate: review the diff
//! and accept it with `cargo insta review` (or `INSTA_UPDATE=always`); with
//! `CI=true` snapshots are never written, so a stale one fails.

use std::path::Path;

fn models() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

#[test]
fn generated_code_of_the_pendulum() {
    let g = codegen::generate(&models().join("teaching/pendulum.gmodel"), None).unwrap();
    let text = codegen::emit::format(&g.tokens).unwrap();
    // The hash depends on the text only; keep the snapshot independent of it.
    let text = text.replace(&format!("{}u64", g.hash), "<hash>u64");
    insta::assert_snapshot!("pendulum_generated", text);
}

#[test]
fn summary_of_the_reference_model() {
    let c = model_dsl::compile_path(&models().join("golfer6.gmodel")).unwrap();
    insta::assert_snapshot!("golfer6_summary", model_dsl::summary(&c.model));
}
