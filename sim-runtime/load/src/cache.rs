//! The content-keyed cache of compiled models: where it lives, the key of a
//! model, the manifest of an entry, finding a usable entry and building one.
//!
//! Layout under the cache folder ([`cache_dir`]):
//!
//! ```text
//! CACHEDIR.TAG                         so backup tools skip the folder
//! models/<stem>-<source hash>-<key>/   one entry per compiled model
//!     manifest                         `name = value` lines, written last
//!     model.rs                         the source that was compiled
//!     gsim_model_<build id>.so         the library (named per build)
//! system/<key>/                        gsim_system built as an rlib
//!     manifest, libgsim_system.rlib, gsim_system.rs
//! keys/<memo>                          a model's key, remembered (below)
//! tmp/                                 builds in progress
//! ```
//!
//! Every folder is built in `tmp/` and renamed into place, so a reader sees a
//! whole entry or none. An entry is used only when its manifest names the key
//! asked for and its library has the size and hash the manifest records.

use crate::compile::{self, FLAGS, Rustc};
use crate::hash::{Hasher128, hex_of};
use crate::shim::{ABI_VERSION, SHIM_SOURCE, SYSTEM_SOURCE};
use crate::{LoadError, LoadOptions};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// Version of the manifest format and of the folder layout.
const FORMAT: u32 = 1;

/// The cache folder `options` name: [`LoadOptions::cache_dir`], else
/// `$GSIM_CACHE_DIR`, else `$XDG_CACHE_HOME/gsim`, else `$HOME/.cache/gsim`
/// (`None` when none of them is set). Relative `XDG_CACHE_HOME` values are
/// ignored, as the XDG specification asks; other relative paths are made
/// absolute against the current folder.
pub fn cache_dir(options: &LoadOptions) -> Option<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    let dir = options
        .cache_dir
        .clone()
        .or_else(|| var("GSIM_CACHE_DIR"))
        .or_else(|| var("XDG_CACHE_HOME").filter(|p| p.is_absolute()).map(|p| p.join("gsim")))
        .or_else(|| var("HOME").map(|h| h.join(".cache").join("gsim")))?;
    Some(std::path::absolute(&dir).unwrap_or(dir))
}

/// A compiled model in the cache.
#[derive(Clone, Debug, PartialEq)]
pub struct CacheEntry {
    /// The entry's folder.
    pub dir: PathBuf,
    /// The shared library in it.
    pub library: PathBuf,
    /// The cache key (32 hex digits; see the crate docs for what it covers).
    pub key: String,
    /// Hash of the model's text and includes ([`codegen::emit::source_hash`]).
    pub source_hash: u64,
    /// The model file it was built from (its canonical path at the time).
    pub model: PathBuf,
    /// When it was built, in seconds since the Unix epoch.
    pub built_unix: u64,
    /// How long the build took, in seconds.
    pub build_seconds: f64,
    /// The compiler that built it (`rustc 1.95.0 (...)`).
    pub rustc: String,
    /// Whether this call compiled it (false: it was found in the cache).
    pub built_now: bool,
}

/// The key of a model library: everything the compiled result depends on.
pub(crate) fn model_key(generated: &str, rustc: &Rustc) -> String {
    Hasher128::new()
        .part(b"gsim-load model library")
        .part(&FORMAT.to_le_bytes())
        .part(&ABI_VERSION.to_le_bytes())
        .part(SHIM_SOURCE.as_bytes())
        .part(SYSTEM_SOURCE.as_bytes())
        .part(rustc.version.as_bytes())
        .part(FLAGS.join(" ").as_bytes())
        .part(b"--crate-type cdylib --crate-name gsim_model")
        .part(generated.as_bytes())
        .hex()
}

/// Where the key of a model is remembered: a memo of [`model_key`] by what
/// it is a function of, without generating the code. The generated text is
/// a function of this program (its codegen) and the model's texts
/// (`source_hash`); the rest of the key, of this program and `rustc`. So the
/// memo's name hashes the running executable's identity (path, size,
/// modification time: any rebuild is a new identity), the source hash and
/// `rustc -vV`. `None` when the executable cannot be identified.
pub(crate) fn key_memo(cache: &Path, source_hash: u64, rustc: &Rustc) -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let meta = std::fs::metadata(&exe).ok()?;
    let modified = meta.modified().ok()?.duration_since(SystemTime::UNIX_EPOCH).ok()?;
    let name = Hasher128::new()
        .part(b"gsim-load key memo")
        .part(&FORMAT.to_le_bytes())
        .part(exe.to_string_lossy().as_bytes())
        .part(&meta.len().to_le_bytes())
        .part(&modified.as_nanos().to_le_bytes())
        .part(&source_hash.to_le_bytes())
        .part(rustc.version.as_bytes())
        .hex();
    Some(cache.join("keys").join(name))
}

/// The key remembered at `memo`, if any (a 32-digit hex string).
pub(crate) fn read_key_memo(memo: &Path) -> Option<String> {
    let key = std::fs::read_to_string(memo).ok()?;
    let key = key.trim();
    (key.len() == 32 && key.bytes().all(|b| b.is_ascii_hexdigit())).then(|| key.to_string())
}

/// Remembers `key` at `memo`, best effort: written aside and renamed, so a
/// reader sees a whole key or none; a failure only costs the next lookup
/// its code generation.
pub(crate) fn write_key_memo(memo: &Path, key: &str) {
    let Some(dir) = memo.parent() else { return };
    if std::fs::create_dir_all(dir).is_err() {
        return;
    }
    let tmp = dir.join(format!(".{}.{}", memo.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()), build_id()));
    if std::fs::write(&tmp, key).is_ok() && std::fs::rename(&tmp, memo).is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
}

/// The key of the `gsim_system` rlib.
fn system_key(rustc: &Rustc) -> String {
    Hasher128::new()
        .part(b"gsim-load gsim_system rlib")
        .part(&FORMAT.to_le_bytes())
        .part(SYSTEM_SOURCE.as_bytes())
        .part(rustc.version.as_bytes())
        .part(FLAGS.join(" ").as_bytes())
        .hex()
}

/// The model's name made a safe folder-name part.
fn safe_stem(path: &Path) -> String {
    let stem = path.file_stem().map_or_else(|| "model".into(), |s| s.to_string_lossy().into_owned());
    let s: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).take(40).collect();
    if s.is_empty() { "model".to_string() } else { s }
}

/// The folder of the entry for `key`.
pub(crate) fn entry_dir(cache: &Path, model: &Path, source_hash: u64, key: &str) -> PathBuf {
    cache.join("models").join(format!("{}-{source_hash:016x}-{key}", safe_stem(model)))
}

/// Whether any entry was built from this model text (by any key). Its key
/// implies its text, so when none was, no key needs computing.
pub(crate) fn any_entry_for(cache: &Path, source_hash: u64) -> bool {
    let needle = format!("-{source_hash:016x}-");
    std::fs::read_dir(cache.join("models"))
        .map(|dir| dir.flatten().any(|e| e.file_name().to_string_lossy().contains(&needle)))
        .unwrap_or(false)
}

/// Whether an entry exists for the model file `model` (by its canonical
/// path, read from the manifests of entries with its stem) built from some
/// other text: the file has changed since it was compiled.
pub(crate) fn compiled_from_other_text(cache: &Path, model: &Path, source_hash: u64) -> bool {
    let Ok(canonical) = std::fs::canonicalize(model) else { return false };
    let prefix = format!("{}-", safe_stem(model));
    let this = format!("-{source_hash:016x}-");
    let Ok(dir) = std::fs::read_dir(cache.join("models")) else { return false };
    dir.flatten().any(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        name.starts_with(&prefix)
            && !name.contains(&this)
            && std::fs::read_to_string(e.path().join("manifest"))
                .map(|t| Manifest::parse(&t).get("model").is_ok_and(|m| Path::new(m) == canonical))
                .unwrap_or(false)
    })
}

/// `name = value` lines.
struct Manifest(Vec<(String, String)>);

/// A manifest value on one line: backslash, newline and carriage return
/// escaped.
fn escape_value(v: &str) -> String {
    v.replace('\\', "\\\\").replace('\n', "\\n").replace('\r', "\\r")
}

/// The inverse of [`escape_value`].
fn unescape_value(v: &str) -> String {
    let mut out = String::with_capacity(v.len());
    let mut chars = v.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('n') => out.push('\n'),
            Some('r') => out.push('\r'),
            Some(other) => out.push(other),
            None => out.push('\\'),
        }
    }
    out
}

impl Manifest {
    fn parse(text: &str) -> Manifest {
        Manifest(
            text.lines()
                .filter(|l| !l.starts_with('#'))
                .filter_map(|l| l.split_once(" = "))
                .map(|(k, v)| (k.trim().to_string(), unescape_value(v)))
                .collect(),
        )
    }

    fn get(&self, name: &str) -> Result<&str, String> {
        self.0.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str()).ok_or_else(|| format!("manifest lacks `{name}`"))
    }

    fn expect(&self, name: &str, want: &str) -> Result<(), String> {
        let got = self.get(name)?;
        if got == want { Ok(()) } else { Err(format!("manifest `{name}` is {got}, expected {want}")) }
    }

    fn render(&self, title: &str) -> String {
        let mut s = format!("# {title}\n");
        for (k, v) in &self.0 {
            // One line each: a newline in a value (a path) must not start another key.
            s.push_str(&format!("{k} = {}\n", escape_value(v)));
        }
        s
    }
}

fn file_hash(path: &Path) -> Result<(u64, String), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Ok((bytes.len() as u64, hex_of(&bytes)))
}

/// Checks that `file` (in `dir`) has the size and hash the manifest records.
fn check_file(m: &Manifest, dir: &Path, field: &str) -> Result<PathBuf, String> {
    let name = m.get(field)?;
    if name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(format!("manifest `{field}` is not a plain file name"));
    }
    let path = dir.join(name);
    let (bytes, hash) = file_hash(&path)?;
    m.expect(&format!("{field}_bytes"), &bytes.to_string())?;
    m.expect(&format!("{field}_hash"), &hash)?;
    Ok(path)
}

fn read_manifest(dir: &Path, key: &str) -> Result<Manifest, String> {
    let path = dir.join("manifest");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let m = Manifest::parse(&text);
    m.expect("format", &FORMAT.to_string())?;
    m.expect("abi", &ABI_VERSION.to_string())?;
    m.expect("key", key)?;
    Ok(m)
}

/// The entry in `dir` if it is whole and was built for `key`; why not
/// otherwise. (Loading the library checks the rest: ABI, hash and sizes.)
pub(crate) fn read_entry(dir: &Path, key: &str, source_hash: u64) -> Result<CacheEntry, String> {
    let m = read_manifest(dir, key)?;
    m.expect("source_hash", &format!("{source_hash:016x}"))?;
    let library = check_file(&m, dir, "library")?;
    Ok(CacheEntry {
        dir: dir.to_path_buf(),
        library,
        key: key.to_string(),
        source_hash,
        model: PathBuf::from(m.get("model")?),
        built_unix: m.get("built_unix")?.parse().map_err(|_| "manifest `built_unix` is not a number")?,
        build_seconds: m.get("build_seconds")?.parse().map_err(|_| "manifest `build_seconds` is not a number")?,
        rustc: m.get("rustc")?.to_string(),
        built_now: false,
    })
}

/// A fresh folder under `cache/tmp`, removed on drop unless installed.
struct TempDir(Option<PathBuf>);

impl TempDir {
    fn new(cache: &Path, what: &str) -> Result<TempDir, LoadError> {
        let tmp = cache.join("tmp");
        std::fs::create_dir_all(&tmp).map_err(|e| LoadError::io(&tmp, e))?;
        sweep(&tmp);
        let dir = tmp.join(format!("{what}.{}", build_id()));
        std::fs::create_dir(&dir).map_err(|e| LoadError::io(&dir, e))?;
        Ok(TempDir(Some(dir)))
    }

    fn path(&self) -> &Path {
        self.0.as_deref().expect("not yet installed")
    }

    /// Renames the folder to `dest` atomically. When `dest` exists,
    /// `keep_existing` decides: true keeps it (another process finished the
    /// same build first) and drops ours; false moves it aside and retries.
    fn install(mut self, dest: &Path, keep_existing: impl Fn(&Path) -> bool) -> Result<(), LoadError> {
        let src = self.0.take().expect("installed once");
        let parent = dest.parent().expect("entries live in a folder");
        std::fs::create_dir_all(parent).map_err(|e| LoadError::io(parent, e))?;
        for _ in 0..5 {
            match std::fs::rename(&src, dest) {
                Ok(()) => return Ok(()),
                Err(_) if dest.exists() => {
                    if keep_existing(dest) {
                        let _ = std::fs::remove_dir_all(&src);
                        return Ok(());
                    }
                    let tmp = src.parent().expect("in tmp/").join(format!("stale.{}", build_id()));
                    if std::fs::rename(dest, &tmp).is_ok() {
                        let _ = std::fs::remove_dir_all(&tmp);
                    }
                }
                Err(e) => {
                    let _ = std::fs::remove_dir_all(&src);
                    return Err(LoadError::io(dest, e));
                }
            }
        }
        let _ = std::fs::remove_dir_all(&src);
        Err(LoadError::io(dest, std::io::Error::other("another process keeps replacing this entry")))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if let Some(d) = self.0.take() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Removes what crashed builds left in `tmp` more than a day ago.
fn sweep(tmp: &Path) {
    let Ok(dir) = std::fs::read_dir(tmp) else { return };
    let day = Duration::from_secs(24 * 3600);
    for e in dir.flatten() {
        let old = e.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_some_and(|a| a > day);
        if old {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// A name no other build (in this or another process) uses.
fn build_id() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Hasher128::new().part(&nanos.to_le_bytes()).part(&std::process::id().to_le_bytes()).part(&n.to_le_bytes()).hex()[..16]
        .to_string()
}

fn unix_now() -> u64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

fn tag(cache: &Path) {
    let tag = cache.join("CACHEDIR.TAG");
    if !tag.exists() {
        let _ = std::fs::write(
            tag,
            "Signature: 8a477f597d28d172789f06886806bc55\n# This folder is a cache of models compiled by gsim.\n# Delete it at any time: it is rebuilt on demand.\n",
        );
    }
}

/// The `gsim_system` rlib for `rustc`, built once per cache and compiler.
fn system_rlib(cache: &Path, rustc: &Rustc) -> Result<PathBuf, LoadError> {
    let key = system_key(rustc);
    let dir = cache.join("system").join(&key);
    let usable = |dir: &Path| read_manifest(dir, &key).and_then(|m| check_file(&m, dir, "rlib"));
    if let Ok(rlib) = usable(&dir) {
        return Ok(rlib);
    }
    let tmp = TempDir::new(cache, "system")?;
    let rlib = compile::build_system(rustc, SYSTEM_SOURCE, tmp.path())?;
    let (bytes, hash) = file_hash(&rlib).map_err(|e| LoadError::io(&rlib, std::io::Error::other(e)))?;
    let m = Manifest(vec![
        ("format".into(), FORMAT.to_string()),
        ("abi".into(), ABI_VERSION.to_string()),
        ("key".into(), key.clone()),
        ("rustc".into(), rustc.release().to_string()),
        ("rlib".into(), "libgsim_system.rlib".into()),
        ("rlib_bytes".into(), bytes.to_string()),
        ("rlib_hash".into(), hash),
    ]);
    let mpath = tmp.path().join("manifest");
    std::fs::write(&mpath, m.render("gsim_system built for gsim's compiled models")).map_err(|e| LoadError::io(&mpath, e))?;
    tmp.install(&dir, |d| usable(d).is_ok())?;
    usable(&dir).map_err(|e| LoadError::io(&dir, std::io::Error::other(e)))
}

/// What a build needs to know of the model.
pub(crate) struct BuildRequest<'a> {
    /// The model file.
    pub(crate) model: &'a Path,
    /// Its name, for messages.
    pub(crate) name: &'a str,
    /// Hash of its texts.
    pub(crate) source_hash: u64,
    /// The generated module (`pub mod model { ... }`).
    pub(crate) generated: &'a str,
    /// Its formatted form, when formatting succeeded (what is compiled).
    pub(crate) formatted: Option<String>,
    /// The key.
    pub(crate) key: &'a str,
    /// The entry this build replaces, if one was found unusable.
    pub(crate) replacing: Option<Rejected>,
}

/// An entry found for the key but not used.
#[derive(Debug)]
pub(crate) struct Rejected {
    /// Why not.
    pub(crate) reason: String,
    /// Its library, when its manifest was whole (it failed to load).
    pub(crate) library: Option<PathBuf>,
}

/// Compiles the model into a new entry for `req.key` and installs it.
pub(crate) fn build_entry(cache: &Path, rustc: &Rustc, req: &BuildRequest<'_>, progress: bool) -> Result<CacheEntry, LoadError> {
    let start = Instant::now();
    let dest = entry_dir(cache, req.model, req.source_hash, req.key);
    let entry_name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    if progress {
        match &req.replacing {
            None => note!("compiling {} (first use; cached as {entry_name}) ...", req.name),
            Some(r) => note!("compiling {} (cached entry unusable: {}; cached as {entry_name}) ...", req.name, r.reason),
        }
    }
    std::fs::create_dir_all(cache).map_err(|e| LoadError::io(cache, e))?;
    tag(cache);
    let rlib = system_rlib(cache, rustc)?;
    let tmp = TempDir::new(cache, &entry_name)?;
    let library = format!("gsim_model_{}.{}", build_id(), std::env::consts::DLL_EXTENSION);
    let body = req.formatted.as_deref().unwrap_or(req.generated);
    let source = format!("{SHIM_SOURCE}\n{body}\n");
    let lib = compile::build_model(rustc, &source, &rlib, tmp.path(), &library, req.name)?;
    let (bytes, hash) = file_hash(&lib).map_err(|e| LoadError::io(&lib, std::io::Error::other(e)))?;
    let seconds = start.elapsed().as_secs_f64();
    let m = Manifest(vec![
        ("format".into(), FORMAT.to_string()),
        ("abi".into(), ABI_VERSION.to_string()),
        ("key".into(), req.key.to_string()),
        ("source_hash".into(), format!("{:016x}", req.source_hash)),
        ("model".into(), std::fs::canonicalize(req.model).unwrap_or_else(|_| req.model.to_path_buf()).display().to_string()),
        ("built_unix".into(), unix_now().to_string()),
        ("build_seconds".into(), format!("{seconds:.3}")),
        ("rustc".into(), rustc.release().to_string()),
        ("library".into(), library),
        ("library_bytes".into(), bytes.to_string()),
        ("library_hash".into(), hash),
    ]);
    let mpath = tmp.path().join("manifest");
    std::fs::write(&mpath, m.render("a model compiled by gsim; delete this folder to drop it"))
        .map_err(|e| LoadError::io(&mpath, e))?;
    // Keep an entry another process installed meanwhile, unless it is the
    // one found unusable.
    let rejected = req.replacing.as_ref().and_then(|r| r.library.as_ref());
    tmp.install(&dest, |d| read_entry(d, req.key, req.source_hash).is_ok_and(|e| Some(&e.library) != rejected))?;
    let mut entry = read_entry(&dest, req.key, req.source_hash).map_err(|reason| LoadError::BadEntry { dir: dest.clone(), reason })?;
    entry.built_now = true;
    if progress {
        note!("compiled {} in {:.1} s", req.name, start.elapsed().as_secs_f64());
    }
    Ok(entry)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_with_a_newline_cannot_forge_a_manifest_line() {
        let forged = "/tmp/a\nkey = forged\\\r";
        let m = Manifest(vec![("model".into(), forged.into()), ("key".into(), "real".into())]);
        let text = m.render("a test");
        assert_eq!(text.lines().count(), 3, "{text}");
        let back = Manifest::parse(&text);
        assert_eq!(back.get("model").unwrap(), forged);
        assert_eq!(back.get("key").unwrap(), "real");
    }
}
