//! Every `unsafe` block of the workspace: opening a compiled model library,
//! reading its exported functions and calling them.
//!
//! The argument that this is sound, in one place (the crate docs repeat it):
//!
//! - **What is loaded.** Only a library this crate built from its own shim
//!   and `codegen`'s output, found in a cache entry whose manifest matches the
//!   key of the current model text and whose file matches the size and hash
//!   recorded when it was built. Loading runs the library's initializers; the
//!   shim and the generated code define none, and `std`'s are sound.
//! - **Signatures.** `gsim_abi_version() -> u32` has the same signature in
//!   every version of the shim and is read first; the other symbols are read
//!   only when it equals [`ABI_VERSION`], which fixes their signatures (the
//!   shim's source is also part of the cache key, so a changed shim never
//!   shares an entry with an old one).
//! - **Calls.** Pointers and lengths come from live Rust slices (`&[f64]` and
//!   `&mut [f64]`, which cannot overlap); the shim checks the lengths, does not
//!   keep the pointers, and catches every panic, so nothing unwinds across the
//!   boundary. No Rust type crosses it: the library has its own `std`.
//! - **Lifetime.** The function pointers are copies taken from the
//!   [`libloading::Library`] held in the same struct; they are private and
//!   used only through `&self`, so never after the library is closed.
//! - **Threads.** The exported functions keep per-thread scratch and a
//!   read-only `OnceLock`, so they may be called from any number of threads.

#![allow(unsafe_code)]

use crate::shim::{ABI_VERSION, EVALUATIONS};
use std::path::Path;

type AbiFn = unsafe extern "C" fn() -> u32;
type HashFn = unsafe extern "C" fn() -> u64;
type CountFn = unsafe extern "C" fn() -> i64;
type LenFn = unsafe extern "C" fn(u64) -> i64;
type EvalFn = unsafe extern "C" fn(u64, *const f64, u64, *mut f64, u64) -> i32;

/// What a library says about itself, for the host to check.
#[derive(Debug)]
pub(crate) struct Exports {
    /// `gsim_source_hash()`.
    pub(crate) source_hash: u64,
    /// `gsim_n_inputs()`.
    pub(crate) n_inputs: i64,
    /// `gsim_n_variants()`.
    pub(crate) n_variants: i64,
    /// Per evaluation, the output length per variant (one value when the
    /// evaluation takes none).
    pub(crate) lens: Vec<Vec<i64>>,
}

/// An open model library and its evaluation functions.
pub(crate) struct Library {
    /// One per [`EVALUATIONS`] entry, in that order.
    evaluations: Vec<EvalFn>,
    /// Kept open as long as the pointers above may be called.
    _library: libloading::Library,
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library").field("evaluations", &self.evaluations.len()).finish_non_exhaustive()
    }
}

fn open_library(path: &Path) -> Result<libloading::Library, libloading::Error> {
    #[cfg(unix)]
    {
        use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};
        // SAFETY: see the module docs, "What is loaded". RTLD_NOW resolves
        // every symbol now (a broken library fails here, not at a call);
        // RTLD_LOCAL keeps its symbols from other libraries, since every
        // model library exports the same names.
        unsafe { Library::open(Some(path), RTLD_NOW | RTLD_LOCAL) }.map(libloading::Library::from)
    }
    #[cfg(not(unix))]
    {
        // SAFETY: see the module docs, "What is loaded".
        unsafe { libloading::Library::new(path) }
    }
}

/// Reads one function pointer of type `T` named `symbol` (NUL-terminated).
///
/// # Safety
/// `T` must be the symbol's true signature.
unsafe fn function<T: Copy>(library: &libloading::Library, symbol: &[u8]) -> Result<T, String> {
    // SAFETY: the caller guarantees the type; the copy is used only while
    // `library` is open (module docs, "Lifetime").
    let s = unsafe { library.get::<T>(symbol) };
    s.map(|s| *s).map_err(|e| format!("missing `{}`: {e}", String::from_utf8_lossy(&symbol[..symbol.len() - 1])))
}

impl Library {
    /// Opens the library at `path`, checks its ABI version and reads what it
    /// exports.
    pub(crate) fn open(path: &Path) -> Result<(Library, Exports), String> {
        let library = open_library(path).map_err(|e| format!("cannot load {}: {e}", path.display()))?;
        // SAFETY: `gsim_abi_version` has this signature in every shim version.
        let abi: AbiFn = unsafe { function(&library, b"gsim_abi_version\0")? };
        // SAFETY: a plain function of no arguments (module docs, "Calls").
        let version = unsafe { abi() };
        if version != ABI_VERSION {
            return Err(format!("library ABI version {version}, this program speaks {ABI_VERSION}"));
        }
        // SAFETY: the ABI version checked just above fixes this signature
        // (module docs, "Signatures"); so for the next four blocks.
        let source_hash: HashFn = unsafe { function(&library, b"gsim_source_hash\0")? };
        // SAFETY: as above.
        let n_inputs: CountFn = unsafe { function(&library, b"gsim_n_inputs\0")? };
        // SAFETY: as above.
        let n_variants: CountFn = unsafe { function(&library, b"gsim_n_variants\0")? };
        let mut evaluations = Vec::with_capacity(EVALUATIONS.len());
        let mut len_fns = Vec::with_capacity(EVALUATIONS.len());
        for e in &EVALUATIONS {
            // SAFETY: as above; every evaluation has the signature `EvalFn`.
            evaluations.push(unsafe { function::<EvalFn>(&library, e.symbol)? });
            // SAFETY: as above; every length function has the signature `LenFn`.
            len_fns.push(unsafe { function::<LenFn>(&library, e.len_symbol)? });
        }
        // SAFETY: functions of no arguments that catch their own panics.
        let (source_hash, n_inputs, n_variants) = unsafe { (source_hash(), n_inputs(), n_variants()) };
        let lens = EVALUATIONS
            .iter()
            .zip(&len_fns)
            .map(|(e, f)| {
                let variants = if e.per_variant { u64::try_from(n_variants).unwrap_or(0) } else { 1 };
                // SAFETY: takes an integer only and catches its own panics.
                (0..variants).map(|v| unsafe { f(v) }).collect()
            })
            .collect();
        Ok((Library { evaluations, _library: library }, Exports { source_hash, n_inputs, n_variants, lens }))
    }

    /// Runs evaluation `index` (into [`EVALUATIONS`]) of `variant` at `x` into
    /// `out`; returns the library's status (0: done).
    pub(crate) fn evaluate(&self, index: usize, variant: usize, x: &[f64], out: &mut [f64]) -> i32 {
        let f = self.evaluations[index];
        // SAFETY: a pointer from the open library with the checked signature;
        // `x` and `out` are live, distinct slices whose true lengths are
        // passed (module docs, "Calls" and "Lifetime").
        unsafe { f(variant as u64, x.as_ptr(), x.len() as u64, out.as_mut_ptr(), out.len() as u64) }
    }
}
