//! Finding `rustc` and running it: `gsim_system` as an rlib, then a model
//! library as a `cdylib` linked against it. No cargo, no network: the sources
//! are in this binary (`shim.rs`) or generated.

use crate::LoadError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// Flags of every build; part of the cache key.
pub(crate) const FLAGS: &[&str] = &[
    "--edition",
    "2024",
    "-C",
    "opt-level=3",
    "-C",
    "codegen-units=16",
    "-C",
    "debuginfo=0",
    "-C",
    "strip=debuginfo",
    "-C",
    "panic=unwind",
    "--cap-lints",
    "allow",
];

/// Crate name of every model library (its file is named per build).
const MODEL_CRATE: &str = "gsim_model";

/// A Rust compiler and what it says it is.
#[derive(Clone, Debug)]
pub(crate) struct Rustc {
    /// The program run.
    pub(crate) path: PathBuf,
    /// Its `rustc -vV` output (part of the cache key).
    pub(crate) version: String,
    /// The folder it runs in (the cache folder).
    pub(crate) cwd: PathBuf,
}

impl Rustc {
    /// The first line of `rustc -vV` (`rustc 1.95.0 (... date)`).
    pub(crate) fn release(&self) -> &str {
        self.version.lines().next().unwrap_or("rustc (unknown)")
    }
}

/// `rustc -vV` per (program, folder), run once per process: rustup picks the
/// toolchain by the folder it runs in, so the version is asked where the
/// builds run.
static VERSIONS: Mutex<Option<HashMap<(PathBuf, PathBuf), String>>> = Mutex::new(None);

fn version_of(program: &Path, cwd: &Path) -> Result<String, String> {
    let key = (program.to_path_buf(), cwd.to_path_buf());
    if let Some(v) = VERSIONS.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert_with(HashMap::new).get(&key) {
        return Ok(v.clone());
    }
    let out = Command::new(program).arg("-vV").current_dir(cwd).output().map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(format!("`{} -vV` failed ({}): {}", program.display(), out.status, tail(&out.stderr)));
    }
    let v = String::from_utf8_lossy(&out.stdout).into_owned();
    if !v.starts_with("rustc ") {
        return Err(format!("`{} -vV` does not look like rustc: {}", program.display(), tail(&out.stdout)));
    }
    VERSIONS.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert_with(HashMap::new).insert(key, v.clone());
    Ok(v)
}

/// Finds the compiler: `explicit` (the [`crate::LoadOptions::rustc`] field),
/// else `$RUSTC`, else `rustc` on `PATH`, else `$HOME/.cargo/bin/rustc`. An
/// explicit choice (the field or `$RUSTC`) that does not work is an error, not
/// a reason to try the next. `cwd` is where builds will run.
pub(crate) fn find_rustc(explicit: Option<&Path>, cwd: &Path) -> Result<Rustc, LoadError> {
    let chosen = explicit.map(|p| (p.to_path_buf(), "the `rustc` option"));
    let chosen = chosen.or_else(|| {
        std::env::var_os("RUSTC").filter(|v| !v.is_empty()).map(|v| (PathBuf::from(v), "$RUSTC"))
    });
    if let Some((path, from)) = chosen {
        return version_of(&path, cwd)
            .map(|version| Rustc { path: path.clone(), version, cwd: cwd.to_path_buf() })
            .map_err(|e| LoadError::NoRustc { tried: format!("{} from {from}: {e}", path.display()) });
    }
    let mut tried = Vec::new();
    let mut candidates = vec![PathBuf::from("rustc")];
    if let Some(home) = std::env::var_os("HOME").filter(|h| !h.is_empty()) {
        candidates.push(Path::new(&home).join(".cargo/bin/rustc"));
    }
    for path in candidates {
        match version_of(&path, cwd) {
            Ok(version) => return Ok(Rustc { path, version, cwd: cwd.to_path_buf() }),
            Err(e) => tried.push(format!("{}: {e}", path.display())),
        }
    }
    Err(LoadError::NoRustc { tried: tried.join("; ") })
}

/// The last lines of a compiler's output, for an error message.
pub(crate) fn tail(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.trim_end().lines().collect();
    let mut s = lines[lines.len().saturating_sub(30)..].join("\n");
    if s.len() > 4000 {
        let cut = s.len() - 4000;
        let cut = (cut..s.len()).find(|&i| s.is_char_boundary(i)).unwrap_or(s.len());
        s = format!("...{}", &s[cut..]);
    }
    s
}

fn run(rustc: &Rustc, mut cmd: Command, what: &str) -> Result<(), LoadError> {
    let out = cmd.output().map_err(|e| LoadError::Build {
        what: what.to_string(),
        message: format!("cannot run {}: {e}", rustc.path.display()),
    })?;
    if out.status.success() {
        Ok(())
    } else {
        Err(LoadError::Build { what: what.to_string(), message: format!("rustc failed ({}):\n{}", out.status, tail(&out.stderr)) })
    }
}

/// `rustc` with the common flags, run where its version was asked (every
/// path passed to it is absolute).
fn command(rustc: &Rustc) -> Command {
    let mut cmd = Command::new(&rustc.path);
    cmd.current_dir(&rustc.cwd).args(FLAGS);
    cmd
}

/// Builds `gsim_system` from `source` into `dir/libgsim_system.rlib`.
pub(crate) fn build_system(rustc: &Rustc, source: &str, dir: &Path) -> Result<PathBuf, LoadError> {
    let src = dir.join("gsim_system.rs");
    std::fs::write(&src, source).map_err(|e| LoadError::io(&src, e))?;
    let mut cmd = command(rustc);
    cmd.args(["--crate-name", "gsim_system", "--crate-type", "rlib", "-o"]).arg(dir.join("libgsim_system.rlib")).arg(&src);
    run(rustc, cmd, "gsim_system")?;
    Ok(dir.join("libgsim_system.rlib"))
}

/// Builds the model library from `source` (the shim and the generated
/// module) into `dir/library`, linked against the rlib `system`.
pub(crate) fn build_model(
    rustc: &Rustc,
    source: &str,
    system: &Path,
    dir: &Path,
    library: &str,
    model: &str,
) -> Result<PathBuf, LoadError> {
    let src = dir.join("model.rs");
    std::fs::write(&src, source).map_err(|e| LoadError::io(&src, e))?;
    let mut extern_arg = std::ffi::OsString::from("gsim_system=");
    extern_arg.push(system);
    let mut cmd = command(rustc);
    cmd.args(["--crate-name", MODEL_CRATE, "--crate-type", "cdylib", "--extern"])
        .arg(extern_arg)
        .arg("-o")
        .arg(dir.join(library))
        .arg(&src);
    run(rustc, cmd, model)?;
    Ok(dir.join(library))
}
