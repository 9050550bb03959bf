//! The files a run reads and writes, handled so that hostile or unlucky
//! input cannot hang, exhaust or corrupt anything: inputs are regular files
//! of bounded size, read as UTF-8 with a located error; JSON objects may not
//! repeat a key (serde would keep the last one silently); outputs are
//! replaced atomically (a reader, a crash or a full disk leaves the old file
//! or the new one, never half of one); and a folder a run writes into can be
//! locked against a second run.

use std::fmt;
use std::fs::{self, File};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The largest input file (STATE, controls, scenario, checkpoint JSON) read:
/// far above any real one (a checkpoint of a 64-gene CMA-ES is ~1 MB), far
/// below what would exhaust memory.
pub const MAX_INPUT_BYTES: u64 = 64 << 20;

/// Why an input file could not be read.
#[derive(Debug)]
pub enum ReadError {
    /// The operating system refused (no such file, permissions, ...).
    Io(io::Error),
    /// A FIFO, device, socket or folder: reading it could block forever or
    /// never end, so it is refused.
    NotRegular(&'static str),
    /// Larger than the limit.
    TooLarge {
        /// The limit in bytes.
        limit: u64,
    },
    /// Not UTF-8 text.
    NotUtf8 {
        /// 1-based line of the first invalid byte.
        line: usize,
        /// 1-based column (in characters) of it.
        col: usize,
        /// Its byte offset.
        offset: usize,
    },
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::Io(e) if e.kind() == io::ErrorKind::NotFound => f.write_str("no such file"),
            ReadError::Io(e) => write!(f, "{e}"),
            ReadError::NotRegular(kind) => write!(f, "it is {kind}, not a regular file"),
            ReadError::TooLarge { limit } => write!(f, "it is larger than {} MiB, the limit of an input file", limit >> 20),
            ReadError::NotUtf8 { line, col, offset } => {
                write!(f, "not UTF-8 text: invalid byte at line {line}, column {col} (byte offset {offset})")
            }
        }
    }
}

impl std::error::Error for ReadError {}

/// What kind of file `meta` describes, in words, if it is not a regular file.
fn irregular(meta: &fs::Metadata) -> Option<&'static str> {
    let t = meta.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("a FIFO (named pipe)");
        }
        if t.is_socket() {
            return Some("a socket");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("a device");
        }
    }
    Some("not a regular file")
}

/// Reads the regular file at `path` as UTF-8 text of at most `limit` bytes.
/// A leading byte-order mark is dropped (editors on Windows write one).
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    // Looked at before opening: opening a FIFO blocks until a writer comes.
    let meta = fs::metadata(path).map_err(ReadError::Io)?;
    if let Some(kind) = irregular(&meta) {
        return Err(ReadError::NotRegular(kind));
    }
    let file = File::open(path).map_err(ReadError::Io)?;
    // Looked at again on the open file: the path may have been replaced.
    if let Some(kind) = irregular(&file.metadata().map_err(ReadError::Io)?) {
        return Err(ReadError::NotRegular(kind));
    }
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(ReadError::Io)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    text_of(bytes)
}

/// UTF-8 text of `bytes` without a byte-order mark, or where it is not.
pub fn text_of(bytes: Vec<u8>) -> Result<String, ReadError> {
    match String::from_utf8(bytes) {
        Ok(mut s) => {
            if s.starts_with('\u{feff}') {
                s.drain(..3);
            }
            Ok(s)
        }
        Err(e) => {
            let offset = e.utf8_error().valid_up_to();
            let valid = std::str::from_utf8(&e.as_bytes()[..offset]).unwrap_or_default();
            let line = valid.matches('\n').count() + 1;
            let col = valid.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            Err(ReadError::NotUtf8 { line, col, offset })
        }
    }
}

/// Checks that no JSON object in `text` repeats a key. The error reads like
/// serde_json's own: ``duplicate key `t_max` at line 3 column 12``. Text that
/// is not JSON passes (the real parse reports it).
pub fn check_unique_keys(text: &str) -> Result<(), String> {
    use serde::de::DeserializeSeed;
    let mut de = serde_json::Deserializer::from_str(text);
    match UniqueKeys.deserialize(&mut de) {
        Err(e) if e.is_data() => Err(e.to_string()),
        _ => Ok(()),
    }
}

/// Parses JSON `text` as a `T`, refusing an object that repeats a key
/// ([`check_unique_keys`]); the error is serde_json's message (located).
pub fn json_from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    check_unique_keys(text)?;
    serde_json::from_str(text).map_err(|e| e.to_string())
}

/// A visitor of any JSON value that fails on a repeated key.
struct UniqueKeys;

impl<'de> serde::de::DeserializeSeed<'de> for UniqueKeys {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for UniqueKeys {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while seq.next_element_seed(UniqueKeys)?.is_some() {}
        Ok(())
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let mut seen = std::collections::HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if !seen.insert(key.clone()) {
                return Err(serde::de::Error::custom(format!("duplicate key `{key}`")));
            }
            map.next_value_seed(UniqueKeys)?;
        }
        Ok(())
    }
}

/// Distinguishes the temporary files of one process's concurrent writes.
static TEMPORARIES: AtomicU64 = AtomicU64::new(0);

/// Replaces `path` atomically with what `write` puts into the temporary
/// path it is given (in the same folder, so that the rename cannot cross
/// file systems): `path` holds the old content or the new one, never a
/// part. The temporary file is removed when anything fails.
pub fn replace_with<E: From<io::Error>>(path: &Path, write: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?;
    let n = TEMPORARIES.fetch_add(1, Ordering::Relaxed);
    // The name ends as the target's does: some writers choose the format by
    // the extension (PNG plots).
    let tmp = dir.join(format!(".tmp-{}-{n}-{}", std::process::id(), name.to_string_lossy()));
    let result = write(&tmp).and_then(|()| {
        File::open(&tmp).and_then(|f| f.sync_all())?;
        fs::rename(&tmp, path).map_err(E::from)
    });
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
        return result;
    }
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Replaces `path` atomically with `bytes` (see [`replace_with`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    replace_with(path, |tmp| {
        let mut f = File::create(tmp)?;
        f.write_all(bytes)?;
        f.flush()
    })
}

/// Checks, before any long work, that `dir` takes new files and that none
/// of `names` in it is something a file cannot replace (a folder).
pub fn check_writable(dir: &Path, names: &[&str]) -> io::Result<()> {
    for name in names {
        let p = dir.join(name);
        if p.is_dir() {
            return Err(io::Error::new(io::ErrorKind::IsADirectory, format!("{} is a folder", p.display())));
        }
    }
    let probe = dir.join(format!(".gsim-probe-{}", std::process::id()));
    File::create(&probe).and_then(|mut f| f.write_all(b"probe"))?;
    fs::remove_file(&probe)
}

/// An exclusive lock on a folder (an OS lock on the file `.gsim.lock` in
/// it), held until dropped. The OS releases it when the process ends in any
/// way, kill -9 included, so a crashed run never leaves a stale lock.
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
    path: PathBuf,
}

/// The name of the lock file in a locked folder.
pub const LOCK_FILE: &str = ".gsim.lock";

impl FolderLock {
    /// Locks `dir` (which must exist), or says that another process holds
    /// it.
    pub fn acquire(dir: &Path) -> Result<FolderLock, String> {
        let path = dir.join(LOCK_FILE);
        let file = fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| format!("cannot lock {}: {e}", dir.display()))?;
        match file.try_lock() {
            Ok(()) => {
                // Who holds it, for the message of the next one to try.
                let _ = file.set_len(0);
                let _ = (&file).write_all(format!("{}\n", std::process::id()).as_bytes());
                Ok(FolderLock { _file: file, path })
            }
            Err(fs::TryLockError::WouldBlock) => {
                let holder = fs::read_to_string(&path).ok().and_then(|s| s.trim().parse::<u32>().ok());
                let who = holder.map_or_else(String::new, |p| format!(" (process {p})"));
                Err(format!("another gsim run{who} is writing into {}; wait for it to end, or choose another folder", dir.display()))
            }
            Err(fs::TryLockError::Error(e)) => Err(format!("cannot lock {}: {e}", dir.display())),
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Held by the test that spawns a process and the one that drops a
    /// lock: a child forked in between shares the lock's open file until it
    /// execs, so the drop would not release it yet.
    static SPAWN_OR_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gsim-files-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_repeated_key_is_named_and_located_at_any_depth() {
        assert_eq!(check_unique_keys(r#"{"a": 1, "b": {"c": [1, {"d": 2}]}}"#), Ok(()));
        let e = check_unique_keys("{\"a\": 1,\n \"b\": {\"c\": 1, \"c\": 2}}").unwrap_err();
        assert!(e.starts_with("duplicate key `c` at line 2"), "{e}");
        let e = check_unique_keys(r#"[{"x": 1}, {"x": 1, "x": 1}]"#).unwrap_err();
        assert!(e.contains("duplicate key `x`"), "{e}");
        // Not JSON: the real parse says so.
        assert_eq!(check_unique_keys("{oops"), Ok(()));
    }

    #[test]
    fn inputs_are_bounded_regular_utf8_files() {
        let d = scratch("read");
        let p = d.join("a.json");
        fs::write(&p, "\u{feff}{}").unwrap();
        assert_eq!(read_text(&p, 100).unwrap(), "{}");
        fs::write(&p, "0123456789").unwrap();
        assert!(matches!(read_text(&p, 9), Err(ReadError::TooLarge { limit: 9 })));
        assert_eq!(read_text(&p, 10).unwrap(), "0123456789");
        fs::write(&p, b"ab\ncd\xffe").unwrap();
        let e = read_text(&p, 100).unwrap_err();
        assert!(matches!(e, ReadError::NotUtf8 { line: 2, col: 3, offset: 5 }), "{e:?}");
        assert!(matches!(read_text(&d, 100), Err(ReadError::NotRegular("a folder"))));
        assert!(matches!(read_text(Path::new("/dev/zero"), 100), Err(ReadError::NotRegular("a device"))));
        assert_eq!(read_text(&d.join("none"), 100).unwrap_err().to_string(), "no such file");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let d = scratch("fifo");
        let p = d.join("pipe");
        let _serial = SPAWN_OR_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let made = std::process::Command::new("mkfifo").arg(&p).status();
        if !made.is_ok_and(|s| s.success()) {
            return; // no mkfifo on this machine: nothing to test
        }
        assert!(matches!(read_text(&p, 100), Err(ReadError::NotRegular("a FIFO (named pipe)"))));
    }

    #[test]
    fn atomic_replacement_leaves_no_temporary_and_keeps_the_old_file_on_failure() {
        let d = scratch("atomic");
        let p = d.join("out.json");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "new");
        let failed: io::Result<()> = replace_with(&p, |tmp| {
            fs::write(tmp, "half")?;
            Err(io::Error::other("disk full"))
        });
        assert!(failed.is_err());
        assert_eq!(fs::read_to_string(&p).unwrap(), "new");
        let names: Vec<_> = fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.json")]);
    }

    #[test]
    fn a_folder_is_locked_once_until_the_lock_drops() {
        let d = scratch("lock");
        let _serial = SPAWN_OR_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let first = FolderLock::acquire(&d).unwrap();
        let e = FolderLock::acquire(&d).unwrap_err();
        assert!(e.contains(&format!("(process {})", std::process::id())), "{e}");
        drop(first);
        FolderLock::acquire(&d).unwrap();
    }

    #[test]
    fn writability_is_checked_before_work() {
        let d = scratch("writable");
        check_writable(&d, &["controls.json"]).unwrap();
        fs::create_dir(d.join("controls.json")).unwrap();
        assert!(check_writable(&d, &["controls.json"]).unwrap_err().to_string().contains("is a folder"));
        assert!(check_writable(&d.join("missing"), &[]).is_err());
    }
}
