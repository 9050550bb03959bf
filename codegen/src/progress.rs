//! What a derivation is doing now, for a watcher on another thread (the
//! `gsim` command prints it when a derivation runs long: a model of
//! thousands of bodies takes minutes, and silence looks like a hang).
//!
//! Reporting is a store behind a mutex, cheap beside the symbolic work
//! between two reports. The record is process-wide: when several
//! derivations run at once it shows the latest report of any of them,
//! which is all a progress line needs.

use std::sync::Mutex;
use std::time::Instant;

/// One step of a derivation.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// What is being derived (`"Kane's equations, body"`).
    pub what: &'static str,
    /// Items done.
    pub done: usize,
    /// Items in all.
    pub total: usize,
    /// Expression nodes so far (the memory the derivation holds grows with it).
    pub nodes: usize,
    /// When the derivation started.
    pub started: Instant,
}

static CURRENT: Mutex<Option<Stage>> = Mutex::new(None);

/// Records that the derivation is at item `done` of `total` of `what`.
pub fn report(what: &'static str, done: usize, total: usize, nodes: usize) {
    if let Ok(mut c) = CURRENT.lock() {
        let started = c.as_ref().map_or_else(Instant::now, |s| s.started);
        *c = Some(Stage { what, done, total, nodes, started });
    }
}

/// Records that no derivation is running.
pub fn finish() {
    if let Ok(mut c) = CURRENT.lock() {
        *c = None;
    }
}

/// The step of the running derivation, if one runs.
pub fn current() -> Option<Stage> {
    CURRENT.lock().ok().and_then(|c| c.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_derivation_reports_its_steps_and_clears_them() {
        let model = model_dsl::compile_path(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/teaching/double-pendulum3d.gmodel"))
            .expect("the model checks")
            .model;
        report("a step", 2, 5, 7);
        let s = current().expect("a step");
        assert_eq!((s.what, s.done, s.total, s.nodes), ("a step", 2, 5, 7));
        crate::derive(&model).expect("derives");
        // Other tests may derive at the same time; this one's derive ended
        // with a finish, so at most another's step is left.
        assert!(current().is_none_or(|s| s.what != "a step"));
    }
}
