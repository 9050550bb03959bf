//! The host's half of the C ABI between this crate and a compiled model
//! library: the shim's source (written in front of the generated module), its
//! version, and the table of evaluations both sides export and import.
//!
//! The table is the one place a new `System` evaluation is registered: add an
//! [`Evaluation`] to [`EVALUATIONS`] here, the matching line to `evaluations!`
//! in `shim/shim.rs`, a `System` method on [`crate::DylibSystem`] calling
//! `self.evaluate(INDEX, ...)`, and bump [`ABI_VERSION`] in both files.

use gsim_system::ModelInfo;

/// Version of the exported functions and their signatures. Must equal
/// `GSIM_ABI_VERSION` in `shim/shim.rs` (a unit test checks).
pub const ABI_VERSION: u32 = 2;

/// Source of the shim (the crate root of every compiled model library).
pub(crate) const SHIM_SOURCE: &str = include_str!("../shim/shim.rs");

/// Source of `gsim-system`, built into an rlib the model library links.
pub(crate) const SYSTEM_SOURCE: &str = include_str!("../../system/src/lib.rs");

/// One evaluation exported by the library: `symbol(variant, x, x_len, out,
/// out_len) -> status` and `len_symbol(variant) -> length`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Evaluation {
    /// Name for messages (the `System` method).
    pub(crate) name: &'static str,
    /// The evaluation's symbol, NUL-terminated.
    pub(crate) symbol: &'static [u8],
    /// Its output-length symbol, NUL-terminated.
    pub(crate) len_symbol: &'static [u8],
    /// Whether it takes a variant (otherwise the variant is ignored).
    pub(crate) per_variant: bool,
    /// Its output length, from the host's own [`ModelInfo`].
    pub(crate) len: fn(&ModelInfo, usize) -> usize,
}

/// Index of `rhs` in [`EVALUATIONS`].
pub(crate) const RHS: usize = 0;
/// Index of `full`.
pub(crate) const FULL: usize = 1;
/// Index of `aux`.
pub(crate) const AUX: usize = 2;
/// Index of `kinematic`.
pub(crate) const KINEMATIC: usize = 3;
/// Index of `constraints`.
pub(crate) const CONSTRAINTS: usize = 4;
/// Index of `energy`.
pub(crate) const ENERGY: usize = 5;

/// Every evaluation, in the order of `evaluations!` in the shim.
pub(crate) const EVALUATIONS: [Evaluation; 6] = [
    Evaluation { name: "rhs", symbol: b"gsim_rhs\0", len_symbol: b"gsim_rhs_len\0", per_variant: true, len: |i, v| i.rhs_len(v) },
    Evaluation { name: "full", symbol: b"gsim_full\0", len_symbol: b"gsim_full_len\0", per_variant: true, len: |i, v| i.full_len(v) },
    Evaluation { name: "aux", symbol: b"gsim_aux\0", len_symbol: b"gsim_aux_len\0", per_variant: false, len: |i, _| i.aux_layout().len },
    Evaluation {
        name: "kinematic",
        symbol: b"gsim_kinematic\0",
        len_symbol: b"gsim_kinematic_len\0",
        per_variant: false,
        len: |i, _| i.kinematic_outputs.len(),
    },
    Evaluation {
        name: "constraints",
        symbol: b"gsim_constraints\0",
        len_symbol: b"gsim_constraints_len\0",
        per_variant: false,
        len: |i, _| i.constraint_layout().len,
    },
    Evaluation { name: "energy", symbol: b"gsim_energy\0", len_symbol: b"gsim_energy_len\0", per_variant: false, len: |_, _| 2 },
];

/// The statuses an evaluation returns: code, name in the shim, meaning.
const STATUSES: [(i32, &str, &str); 6] = [
    (0, "STATUS_OK", "done"),
    (1, "STATUS_BAD_VARIANT", "no such variant"),
    (2, "STATUS_BAD_INPUT", "input vector too short"),
    (3, "STATUS_BAD_OUTPUT", "output buffer too short"),
    (4, "STATUS_NULL", "null pointer"),
    (5, "STATUS_PANIC", "the compiled code panicked (its message is above)"),
];

/// What a status from the library means.
pub(crate) fn status_message(status: i32) -> &'static str {
    STATUSES.iter().find(|s| s.0 == status).map_or("unknown status", |s| s.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shim_agrees_with_the_host() {
        assert!(SHIM_SOURCE.contains(&format!("pub const GSIM_ABI_VERSION: u32 = {ABI_VERSION};")));
        let mut at = 0;
        for e in EVALUATIONS {
            let name = std::str::from_utf8(&e.symbol[..e.symbol.len() - 1]).unwrap();
            let len = std::str::from_utf8(&e.len_symbol[..e.len_symbol.len() - 1]).unwrap();
            let line = format!("    {name}, {len}, per_variant: {}, ", e.per_variant);
            let found = SHIM_SOURCE[at..].find(&line).unwrap_or_else(|| panic!("shim lacks `{line}` (in this order)"));
            at += found + line.len();
        }
        for (code, name, _) in STATUSES {
            let line = format!("pub const {name}: i32 = {code};");
            assert!(SHIM_SOURCE.contains(&line), "shim lacks `{line}`");
        }
        assert_eq!(SHIM_SOURCE.matches(": i32 = ").count(), STATUSES.len(), "a status the host does not know");
    }
}
