//! [`DylibSystem`]: a model compiled into a shared library, behind
//! [`System`]. The unsafe calls live in `ffi.rs`; this file checks what the
//! library exports against the host's own derivation and turns the status
//! codes into the panics every back end gives for a misuse.

use crate::CacheEntry;
use crate::ffi::{Exports, Library};
use crate::shim::{AUX, CONSTRAINTS, ENERGY, EVALUATIONS, FULL, KINEMATIC, RHS, status_message};
use gsim_system::{ModelInfo, Scratch, System};
use std::path::{Path, PathBuf};

/// A model's equations in a library compiled by this crate (see the crate
/// docs); [`crate::open`] gives one as [`crate::Backend::Cached`]. Its
/// [`ModelInfo`] is the host's own, derived from the same model text; the
/// library's sizes and source hash were checked against it. It needs no
/// [`Scratch`] from the caller (the library keeps one per thread).
#[derive(Debug)]
pub struct DylibSystem {
    info: ModelInfo,
    path: PathBuf,
    /// Held as long as the system, so its functions stay loaded.
    library: Library,
}

impl DylibSystem {
    /// Loads the library of `entry` and checks it against `info`, the host's
    /// [`ModelInfo`] of the model text whose hash is `entry.source_hash`.
    /// Crate-private: loading a library runs its code, so only entries this
    /// crate found or built under the current key are loaded (see `ffi.rs`).
    pub(crate) fn load(entry: &CacheEntry, info: ModelInfo) -> Result<DylibSystem, String> {
        let (library, exports) = Library::open(&entry.library)?;
        check(&exports, &info, entry.source_hash)?;
        Ok(DylibSystem { info, path: entry.library.clone(), library })
    }

    /// The library file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn evaluate(&self, index: usize, variant: usize, x: &[f64], out: &mut [f64]) {
        let status = self.library.evaluate(index, variant, x, out);
        if status != 0 {
            let e = &EVALUATIONS[index];
            let v = if e.per_variant { format!(" of variant {variant}") } else { String::new() };
            panic!(
                "compiled model `{}` ({}): {}{v} (x: {}, out: {}) failed: {}",
                self.info.name,
                self.path.display(),
                e.name,
                x.len(),
                out.len(),
                status_message(status)
            );
        }
    }
}

/// Whether the library's view of the model is the host's.
fn check(exports: &Exports, info: &ModelInfo, source_hash: u64) -> Result<(), String> {
    if exports.source_hash != source_hash {
        return Err(format!("library built from text {:016x}, model text is {source_hash:016x}", exports.source_hash));
    }
    let want = |what: &str, got: i64, want: usize| {
        if usize::try_from(got).ok() == Some(want) { Ok(()) } else { Err(format!("library has {got} {what}, model has {want}")) }
    };
    want("inputs", exports.n_inputs, info.n_inputs())?;
    want("variants", exports.n_variants, info.variants.len())?;
    for (e, lens) in EVALUATIONS.iter().zip(&exports.lens) {
        let variants = if e.per_variant { info.variants.len() } else { 1 };
        if lens.len() != variants {
            return Err(format!("library reports {} lengths of `{}`, expected {variants}", lens.len(), e.name));
        }
        for (v, &got) in lens.iter().enumerate() {
            want(&format!("outputs of `{}` (variant {v})", e.name), got, (e.len)(info, v))?;
        }
    }
    Ok(())
}

impl System for DylibSystem {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// None: the library keeps its own scratch per thread.
    fn scratch_len(&self) -> usize {
        0
    }

    fn rhs(&self, variant: usize, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(RHS, variant, x, out);
    }

    fn full(&self, variant: usize, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(FULL, variant, x, out);
    }

    fn aux(&self, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(AUX, 0, x, out);
    }

    fn kinematic(&self, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(KINEMATIC, 0, x, out);
    }

    fn constraints(&self, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(CONSTRAINTS, 0, x, out);
    }

    fn energy(&self, x: &[f64], _scratch: &mut Scratch, out: &mut [f64]) {
        self.evaluate(ENERGY, 0, x, out);
    }

    fn backend(&self) -> &'static str {
        "compiled"
    }
}
