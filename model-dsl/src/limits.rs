//! Resource limits on a model's text, so that a hostile or broken model is
//! rejected with a located error rather than exhausting the stack, memory or
//! time of the process checking it (documented in `docs/language.md`,
//! *Limits on the text*).

/// Deepest nesting accepted: brackets of every kind (`( [ {`, calls
/// included), unary signs in a row, `^` in a chain, and `for` blocks each count
/// one level. Parsing (pest's generated parser), checking and dropping a model
/// recurse once or a few times per level; in a debug build the costliest kind
/// (`dot(a, b*dot(...))`) takes about 14 KiB of stack a level, so 64 levels
/// stay under 1 MiB, half the 2 MiB of a spawned thread. No hand-written or
/// generated model comes near it: flat sums and products of any length do
/// not nest.
pub const MAX_NESTING: usize = 64;

/// Largest file accepted, the root model and each included file alike.
/// Checking costs about 1.3 s and 100 MB per MiB of statements (release
/// build), so a model at the limit takes some 20 s and 1.6 GB.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// Largest total of all files of one model (root and includes): the same
/// bound on the whole model as on one file.
pub const MAX_MODEL_BYTES: u64 = 16 << 20;

/// Deepest chain of includes (a file including a file including ...).
pub const MAX_INCLUDE_DEPTH: usize = 64;

/// The "nested too deeply" message, one wording everywhere.
pub(crate) fn too_deep() -> String {
    format!("nested too deeply (more than {MAX_NESTING} levels)")
}
