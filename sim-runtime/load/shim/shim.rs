//! The C-ABI shim of a model compiled by `gsim-load`.
//!
//! `gsim-load` writes this file, followed by the module `model` that
//! `codegen` generated for one model file, into a crate-less source and builds
//! it with `rustc` as a `cdylib`. The library has its own copy of `std` and of
//! `gsim_system`, so no Rust type crosses its boundary: the host calls the
//! `extern "C"` functions below with integers and raw pointers to `f64`
//! arrays, and every function returns a status code or a number.
//!
//! Inside, each evaluation checks the lengths it is given against the model's
//! own sizes, builds slices, runs the generated `System` method with a
//! thread-local `Scratch`, and catches any panic so that none crosses the
//! boundary (unwinding out of an `extern "C"` function would abort the host).
//!
//! **Adding a `System` method** means adding one line to `evaluations!` below
//! (and one entry to `EVALUATIONS` in the host's `shim.rs`), then bumping
//! `GSIM_ABI_VERSION` in both places.

#![allow(dead_code, unreachable_pub, missing_docs, clippy::all)]
#![deny(unsafe_op_in_unsafe_fn)]

use gsim_system::{ModelInfo, Scratch, System};
use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Version of the functions below and their signatures; the host refuses a
/// library whose version differs. `gsim_abi_version` itself never changes.
pub const GSIM_ABI_VERSION: u32 = 2;

/// Status: the evaluation ran and wrote its outputs.
pub const STATUS_OK: i32 = 0;
/// Status: no such variant.
pub const STATUS_BAD_VARIANT: i32 = 1;
/// Status: the input vector is shorter than `[t, q, u, constants, inputs]`.
pub const STATUS_BAD_INPUT: i32 = 2;
/// Status: the output buffer is shorter than the evaluation's length.
pub const STATUS_BAD_OUTPUT: i32 = 3;
/// Status: a null pointer with a nonzero length.
pub const STATUS_NULL: i32 = 4;
/// Status: the generated code panicked (its message went to stderr).
pub const STATUS_PANIC: i32 = 5;

thread_local! {
    /// Working memory of the generated code, one per calling thread.
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch(Vec::new()));
}

/// Runs `f`, turning a panic into `fallback`.
fn guard<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(fallback)
}

/// The model's sizes, as the generated code sees them.
fn info() -> &'static ModelInfo {
    model::Model.info()
}

/// Always the first symbol the host reads; its signature never changes.
#[unsafe(no_mangle)]
pub extern "C" fn gsim_abi_version() -> u32 {
    GSIM_ABI_VERSION
}

/// Hash of the model text the library was generated from.
#[unsafe(no_mangle)]
pub extern "C" fn gsim_source_hash() -> u64 {
    model::SOURCE_HASH
}

/// Length of the input vector `[t, q, u, constants, inputs]` (-1 on a panic).
#[unsafe(no_mangle)]
pub extern "C" fn gsim_n_inputs() -> i64 {
    guard(-1, || info().n_inputs() as i64)
}

/// Number of constraint variants (-1 on a panic).
#[unsafe(no_mangle)]
pub extern "C" fn gsim_n_variants() -> i64 {
    guard(-1, || info().variants.len() as i64)
}

/// One evaluation behind the boundary: checks, slices, the generated method.
///
/// # Safety
/// `x` must be valid for reading `x_len` values and `out` for writing
/// `out_len` values (either may be null when its length is 0), and `out` must
/// not overlap `x`.
unsafe fn evaluate(
    per_variant: bool,
    variant: u64,
    x: *const f64,
    x_len: u64,
    out: *mut f64,
    out_len: u64,
    len: impl FnOnce(&ModelInfo, usize) -> usize,
    call: impl FnOnce(&model::Model, usize, &[f64], &mut Scratch, &mut [f64]),
) -> i32 {
    guard(STATUS_PANIC, || {
        let info = info();
        let (Ok(v), Ok(x_len), Ok(out_len)) = (usize::try_from(variant), usize::try_from(x_len), usize::try_from(out_len))
        else {
            return STATUS_BAD_VARIANT;
        };
        if per_variant && v >= info.variants.len() {
            return STATUS_BAD_VARIANT;
        }
        if x_len < info.n_inputs() {
            return STATUS_BAD_INPUT;
        }
        if out_len < len(info, v) {
            return STATUS_BAD_OUTPUT;
        }
        if (x.is_null() && x_len > 0) || (out.is_null() && out_len > 0) {
            return STATUS_NULL;
        }
        let x: &[f64] = if x_len == 0 {
            &[]
        } else {
            // SAFETY: non-null, valid for `x_len` reads (the caller's contract).
            unsafe { std::slice::from_raw_parts(x, x_len) }
        };
        let out: &mut [f64] = if out_len == 0 {
            &mut []
        } else {
            // SAFETY: non-null, valid for `out_len` writes, not aliased (the
            // caller's contract).
            unsafe { std::slice::from_raw_parts_mut(out, out_len) }
        };
        SCRATCH.with_borrow_mut(|s| call(&model::Model, v, x, s, out));
        STATUS_OK
    })
}

/// Exports, per evaluation, `NAME(variant, x, x_len, out, out_len) -> status`
/// and `NAME_len(variant) -> output length` (-1 for no such variant).
macro_rules! evaluations {
    ($($name:ident, $len_name:ident, per_variant: $per_variant:literal, len: $len:expr, call: $call:expr;)*) => {$(
        /// Output length of this evaluation for `variant` (-1: no such variant).
        #[unsafe(no_mangle)]
        pub extern "C" fn $len_name(variant: u64) -> i64 {
            guard(-1, || {
                let info = info();
                match usize::try_from(variant) {
                    Ok(v) if !$per_variant || v < info.variants.len() => {
                        let len: fn(&ModelInfo, usize) -> usize = $len;
                        len(info, v) as i64
                    }
                    _ => -1,
                }
            })
        }

        /// Runs this evaluation (see `evaluate` for the pointer contract).
        ///
        /// # Safety
        /// As `evaluate`.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(variant: u64, x: *const f64, x_len: u64, out: *mut f64, out_len: u64) -> i32 {
            let len: fn(&ModelInfo, usize) -> usize = $len;
            let call: fn(&model::Model, usize, &[f64], &mut Scratch, &mut [f64]) = $call;
            // SAFETY: forwarded from this function's own contract.
            unsafe { evaluate($per_variant, variant, x, x_len, out, out_len, len, call) }
        }
    )*};
}

// One line per `System` evaluation, in the order of the host's `EVALUATIONS`.
evaluations! {
    gsim_rhs, gsim_rhs_len, per_variant: true, len: |i, v| i.rhs_len(v), call: |m, v, x, s, o| m.rhs(v, x, s, o);
    gsim_full, gsim_full_len, per_variant: true, len: |i, v| i.full_len(v), call: |m, v, x, s, o| m.full(v, x, s, o);
    gsim_aux, gsim_aux_len, per_variant: false, len: |i, _| i.aux_layout().len, call: |m, _, x, s, o| m.aux(x, s, o);
    gsim_kinematic, gsim_kinematic_len, per_variant: false, len: |i, _| i.kinematic_outputs.len(), call: |m, _, x, s, o| m.kinematic(x, s, o);
    gsim_constraints, gsim_constraints_len, per_variant: false, len: |i, _| i.constraint_layout().len, call: |m, _, x, s, o| m.constraints(x, s, o);
    gsim_energy, gsim_energy_len, per_variant: false, len: |_, _| 2, call: |m, _, x, s, o| m.energy(x, s, o);
}

// The generated module `model` follows.
