//! The compiled-model cache end to end: each test builds small models into a
//! cache folder of its own and checks what `open` and `compile_cached` give.

use gsim_load::{Backend, BackendChoice, CacheEntry, LoadError, LoadOptions, LoadedModel, compile_cached, open};
use gsim_system::{Scratch, System};
use std::path::{Path, PathBuf};

/// A folder removed when dropped.
struct Temp(PathBuf);

impl Temp {
    fn new(name: &str) -> Temp {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("gsim-load-test-{}-{n}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Temp(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// A copy of a bundled model in `dir`, with `edit` applied to its text (a
/// trailing comment by default, so that no bundled code matches it).
fn copy_model(rel: &str, dir: &Path, edit: impl FnOnce(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(models().join(rel)).unwrap();
    let dest = dir.join(Path::new(rel).file_name().unwrap());
    std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
    std::fs::write(&dest, edit(text)).unwrap();
    dest
}

fn commented(text: String) -> String {
    format!("{text}\n% a copy for the gsim-load tests\n")
}

fn options(cache: &Path, backend: BackendChoice) -> LoadOptions {
    LoadOptions { backend, cache_dir: Some(cache.to_path_buf()), ..LoadOptions::default() }
}

fn open_with(path: &Path, cache: &Path, backend: BackendChoice) -> LoadedModel {
    open(path, &options(cache, backend)).unwrap_or_else(|e| panic!("{e}"))
}

fn entry(m: &LoadedModel) -> &CacheEntry {
    match &m.backend {
        Backend::Cached(dir) => {
            let e = m.entry.as_ref().expect("a cached model has its entry");
            assert_eq!(&e.dir, dir);
            e
        }
        other => panic!("expected a cached model, got {other:?}"),
    }
}

/// A small deterministic generator (xorshift64*), uniform in [lo, hi).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

/// A random input vector: angles, speeds, constants scaled from their
/// defaults, inputs.
fn random_x(sys: &dyn System, rng: &mut Rng) -> Vec<f64> {
    let info = sys.info();
    let mut x = vec![rng.uniform(0.0, 1.0)];
    x.extend(info.coordinates.iter().map(|_| rng.uniform(-3.0, 3.0)));
    x.extend(info.speeds.iter().map(|_| rng.uniform(-5.0, 5.0)));
    x.extend(info.constant_defaults.iter().map(|&c| if c == 0.0 { rng.uniform(-1.0, 1.0) } else { c * rng.uniform(0.5, 1.5) }));
    x.extend(info.inputs.iter().map(|_| rng.uniform(-10.0, 10.0)));
    assert_eq!(x.len(), info.n_inputs());
    x
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

/// Every evaluation of `a` and `b` at `states` random states, every variant.
fn assert_bit_for_bit(a: &dyn System, b: &dyn System, states: usize, seed: u64) {
    assert_eq!(a.info(), b.info());
    let info = a.info();
    let (mut sa, mut sb) = (Scratch::for_system(a), Scratch::for_system(b));
    let mut rng = Rng(seed);
    for _ in 0..states {
        let x = random_x(a, &mut rng);
        for v in 0..info.variants.len() {
            for (name, n) in [("rhs", info.rhs_len(v)), ("full", info.full_len(v))] {
                let (mut oa, mut ob) = (vec![f64::NAN; n], vec![f64::NAN; n]);
                if name == "rhs" {
                    a.rhs(v, &x, &mut sa, &mut oa);
                    b.rhs(v, &x, &mut sb, &mut ob);
                } else {
                    a.full(v, &x, &mut sa, &mut oa);
                    b.full(v, &x, &mut sb, &mut ob);
                }
                assert!(same_bits(&oa, &ob), "{name} of variant {v} at {x:?}:\n{oa:?}\n{ob:?}");
            }
        }
        let n = info.aux_layout().len;
        let (mut oa, mut ob) = (vec![f64::NAN; n], vec![f64::NAN; n]);
        a.aux(&x, &mut sa, &mut oa);
        b.aux(&x, &mut sb, &mut ob);
        assert!(same_bits(&oa, &ob), "aux at {x:?}");
        let n = info.kinematic_outputs.len();
        let (mut oa, mut ob) = (vec![f64::NAN; n], vec![f64::NAN; n]);
        a.kinematic(&x, &mut sa, &mut oa);
        b.kinematic(&x, &mut sb, &mut ob);
        assert!(same_bits(&oa, &ob), "kinematic at {x:?}");
    }
}

#[test]
fn compiled_agrees_with_the_interpreter_bit_for_bit() {
    let tmp = Temp::new("bits");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/double-pendulum3d.gmodel", tmp.path(), commented);
    let compiled = open_with(&model, &cache, BackendChoice::Compiled);
    assert!(entry(&compiled).built_now);
    assert_eq!(compiled.system.backend(), "compiled");
    let interp = open_with(&model, &cache, BackendChoice::Interpreted);
    assert_eq!(interp.backend, Backend::Interpreted);
    assert!(compiled.system.info().variants.len() >= 2, "the test wants several variants");
    assert_bit_for_bit(&*compiled.system, &*interp.system, 500, 1);

    // From several threads at once (each has its own scratch in the library).
    std::thread::scope(|s| {
        for seed in 2..5 {
            let (c, i) = (&compiled.system, &interp.system);
            s.spawn(move || assert_bit_for_bit(&**c, &**i, 200, seed));
        }
    });
}

#[test]
fn a_second_open_finds_the_entry_without_compiling() {
    let tmp = Temp::new("again");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);

    // Auto never compiles.
    let auto = open_with(&model, &cache, BackendChoice::Auto);
    assert_eq!(auto.backend, Backend::Interpreted);
    assert!(!cache.join("models").exists());

    let first = compile_cached(&model, &options(&cache, BackendChoice::Compiled)).unwrap();
    assert!(first.built_now);
    assert_eq!(first.model, std::fs::canonicalize(&model).unwrap());
    assert!(first.library.starts_with(&first.dir) && first.library.exists());
    assert!(first.rustc.starts_with("rustc "));
    let manifest = std::fs::read_to_string(first.dir.join("manifest")).unwrap();
    assert!(manifest.contains(&format!("key = {}", first.key)), "{manifest}");

    for choice in [BackendChoice::Auto, BackendChoice::Compiled] {
        let m = open_with(&model, &cache, choice);
        let e = entry(&m);
        assert!(!e.built_now, "{choice:?} compiled again");
        assert_eq!(e.dir, first.dir);
        assert_eq!(e.key, first.key);
    }
    let again = compile_cached(&model, &options(&cache, BackendChoice::Compiled)).unwrap();
    assert!(!again.built_now);
    assert_eq!(again.library, first.library);
}

/// The key memo (`keys/`) spares a second open the code generation; it is
/// only a shortcut: a memo that is garbage, or names a key with no entry,
/// is overruled by the key computed from the code, and then corrected.
#[test]
fn a_remembered_key_is_a_shortcut_never_an_authority() {
    let tmp = Temp::new("memo");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let built = compile_cached(&model, &options(&cache, BackendChoice::Compiled)).unwrap();
    let memos: Vec<PathBuf> = std::fs::read_dir(cache.join("keys")).unwrap().flatten().map(|e| e.path()).collect();
    assert_eq!(memos.len(), 1, "{memos:?}");
    let memo = &memos[0];
    assert_eq!(std::fs::read_to_string(memo).unwrap(), built.key);
    let wrong = "0123456789abcdef0123456789abcdef";
    assert_ne!(wrong, built.key);
    for (what, text) in [("garbage", "not a key"), ("a key without an entry", wrong), ("empty", "")] {
        std::fs::write(memo, text).unwrap();
        for choice in [BackendChoice::Auto, BackendChoice::Compiled] {
            let m = open_with(&model, &cache, choice);
            let e = entry(&m);
            assert!(!e.built_now, "{what}, {choice:?}: compiled again");
            assert_eq!(e.dir, built.dir, "{what}, {choice:?}");
            assert_eq!(std::fs::read_to_string(memo).unwrap(), built.key, "{what}, {choice:?}: the memo is corrected");
            std::fs::write(memo, text).unwrap();
        }
    }
    // Without its memo, an open computes the key and remembers it.
    std::fs::remove_file(memo).unwrap();
    assert_eq!(entry(&open_with(&model, &cache, BackendChoice::Auto)).dir, built.dir);
    assert_eq!(std::fs::read_to_string(memo).unwrap(), built.key);
}

#[test]
fn an_edited_model_gets_a_new_key_and_never_a_stale_entry() {
    let tmp = Temp::new("edit");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let original = std::fs::read_to_string(&model).unwrap();
    let old = open_with(&model, &cache, BackendChoice::Compiled);
    let old_entry = entry(&old).clone();

    // A different length changes the equations' defaults; damping on changes
    // the equations themselves.
    let edited = original.replace("L = 0.8 m", "L = 0.9 m").replace("C = 0 N*m*s/rad", "C = 0.02 N*m*s/rad");
    assert_ne!(edited, original);
    std::fs::write(&model, &edited).unwrap();
    let auto = open_with(&model, &cache, BackendChoice::Auto);
    assert_eq!(auto.backend, Backend::Interpreted, "the entry of the old text was used");
    assert_ne!(auto.source_hash, old.source_hash);

    let new = open_with(&model, &cache, BackendChoice::Compiled);
    let new_entry = entry(&new);
    assert!(new_entry.built_now);
    assert_ne!(new_entry.key, old_entry.key);
    assert_ne!(new_entry.dir, old_entry.dir);
    assert!(old_entry.dir.exists(), "the old entry stays until the cache is cleared");
    assert_bit_for_bit(&*new.system, &*auto.system, 50, 7);

    // Back to the old text: its entry is found again.
    std::fs::write(&model, &original).unwrap();
    let back = open_with(&model, &cache, BackendChoice::Auto);
    assert_eq!(entry(&back).dir, old_entry.dir);
    assert!(!entry(&back).built_now);

    // A stale entry dressed up as the new one (the old library under the new
    // key, its manifest rewritten to match) is refused: the library says
    // which text it was built from.
    std::fs::write(&model, &edited).unwrap();
    std::fs::remove_dir_all(&new_entry.dir).unwrap();
    std::fs::create_dir_all(&new_entry.dir).unwrap();
    for f in std::fs::read_dir(&old_entry.dir).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), new_entry.dir.join(f.file_name())).unwrap();
    }
    let manifest = std::fs::read_to_string(new_entry.dir.join("manifest")).unwrap();
    let manifest = manifest
        .replace(&old_entry.key, &new_entry.key)
        .replace(&format!("{:016x}", old_entry.source_hash), &format!("{:016x}", new_entry.source_hash));
    std::fs::write(new_entry.dir.join("manifest"), manifest).unwrap();
    let auto = open_with(&model, &cache, BackendChoice::Auto);
    assert_eq!(auto.backend, Backend::Interpreted, "a stale library was used");
    let rebuilt = open_with(&model, &cache, BackendChoice::Compiled);
    assert!(entry(&rebuilt).built_now);
    assert_bit_for_bit(&*rebuilt.system, &*auto.system, 50, 8);
}

#[test]
fn a_corrupted_entry_is_skipped_or_rebuilt() {
    let tmp = Temp::new("corrupt");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let reference = open_with(&model, &cache, BackendChoice::Interpreted);
    let built = compile_cached(&model, &options(&cache, BackendChoice::Compiled)).unwrap();

    // Each damage is done in place, so only to a library no thread of this
    // process has run: a thread that called into a library keeps it mapped
    // (until the process exits), and overwriting a mapped library crashes the
    // process, as for any shared library. (The cache itself never writes in
    // place.) Hence the rebuilt entries are only loaded here, and the last
    // one is run at the end.
    type Damage = fn(&CacheEntry);
    let damages: [(&str, Damage); 4] = [
        ("truncated library", |e| {
            let len = std::fs::metadata(&e.library).unwrap().len();
            std::fs::OpenOptions::new().write(true).open(&e.library).unwrap().set_len(len / 2).unwrap();
        }),
        ("library replaced by garbage", |e| {
            let len = std::fs::metadata(&e.library).unwrap().len() as usize;
            std::fs::write(&e.library, vec![0x5a; len]).unwrap();
        }),
        ("bad manifest", |e| std::fs::write(e.dir.join("manifest"), "format = 1\nkey = nonsense\n").unwrap()),
        ("no manifest", |e| std::fs::remove_file(e.dir.join("manifest")).unwrap()),
    ];
    let mut current = built;
    for (what, damage) in damages {
        damage(&current);
        let auto = open_with(&model, &cache, BackendChoice::Auto);
        assert_eq!(auto.backend, Backend::Interpreted, "{what}: a damaged entry was used");
        let m = open_with(&model, &cache, BackendChoice::Compiled);
        let e = entry(&m).clone();
        assert!(e.built_now, "{what}: not rebuilt");
        assert_eq!(e.dir, current.dir, "{what}: rebuilt under the same key");
        assert_ne!(e.library, current.library, "{what}: every build names its library afresh");
        current = e;
    }
    let last = open_with(&model, &cache, BackendChoice::Auto);
    assert_eq!(entry(&last).library, current.library);
    assert_bit_for_bit(&*last.system, &*reference.system, 20, 3);
    // Nothing is left behind in tmp/.
    let leftovers: Vec<_> = std::fs::read_dir(cache.join("tmp")).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_missing_or_failing_rustc_is_a_clear_error() {
    let tmp = Temp::new("rustc");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let missing = tmp.path().join("no-such-rustc");
    let opts = |rustc: &Path, backend| LoadOptions { rustc: Some(rustc.to_path_buf()), ..options(&cache, backend) };

    let err = open(&model, &opts(&missing, BackendChoice::Compiled)).unwrap_err();
    assert!(matches!(err, LoadError::NoRustc { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("no-such-rustc") && msg.contains("Rust compiler"), "{msg}");
    let err = compile_cached(&model, &opts(&missing, BackendChoice::Compiled)).unwrap_err();
    assert!(matches!(err, LoadError::NoRustc { .. }), "{err:?}");
    // Auto does not need a compiler.
    assert_eq!(open(&model, &opts(&missing, BackendChoice::Auto)).unwrap().backend, Backend::Interpreted);

    // A compiler that fails: its messages are quoted.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let fake = tmp.path().join("fake-rustc");
        std::fs::write(
            &fake,
            "#!/bin/sh\nif [ \"$1\" = -vV ]; then echo 'rustc 0.0.0-fake'; exit 0; fi\necho 'error: the fake compiler refuses' >&2\nexit 1\n",
        )
        .unwrap();
        std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
        let err = open(&model, &opts(&fake, BackendChoice::Compiled)).unwrap_err();
        assert!(matches!(err, LoadError::Build { .. }), "{err:?}");
        assert!(err.to_string().contains("the fake compiler refuses"), "{err}");
        let not_rustc = tmp.path().join("not-rustc");
        std::fs::write(&not_rustc, "#!/bin/sh\necho hello\n").unwrap();
        std::fs::set_permissions(&not_rustc, std::fs::Permissions::from_mode(0o755)).unwrap();
        let err = open(&model, &opts(&not_rustc, BackendChoice::Compiled)).unwrap_err();
        assert!(matches!(err, LoadError::NoRustc { .. }), "{err:?}");
    }
}

#[test]
fn an_edited_copy_next_to_the_bundled_models_is_not_taken_for_them() {
    let tmp = Temp::new("bundled");
    let cache = tmp.path().join("cache");
    let dir = tmp.path().join("models/teaching");
    let same = copy_model("teaching/pendulum.gmodel", &dir, |t| t);
    assert!(models::find(&same).is_some(), "by name, this path is the bundled pendulum");
    for choice in [BackendChoice::Auto, BackendChoice::Compiled] {
        assert_eq!(open_with(&same, &cache, choice).backend, Backend::Bundled, "{choice:?}");
    }

    let edited = copy_model("teaching/pendulum.gmodel", &dir, |t| t.replace("M = 1.5 kg", "M = 2.5 kg"));
    assert!(models::find(&edited).is_some());
    let auto = open_with(&edited, &cache, BackendChoice::Auto);
    assert_eq!(auto.backend, Backend::Interpreted);
    let compiled = open_with(&edited, &cache, BackendChoice::Compiled);
    assert!(entry(&compiled).built_now);
    let bundled = gsim_load::open_bundled("teaching/pendulum.gmodel").unwrap();
    assert_ne!(compiled.system.info().constant_defaults, bundled.system.info().constant_defaults);
    assert_bit_for_bit(&*compiled.system, &*auto.system, 50, 5);
}

#[test]
fn two_builds_of_one_model_at_once_agree() {
    let tmp = Temp::new("race");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let opts = options(&cache, BackendChoice::Compiled);
    let entries: Vec<CacheEntry> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2).map(|_| s.spawn(|| compile_cached(&model, &opts).unwrap())).collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(entries[0].dir, entries[1].dir);
    let m = open_with(&model, &cache, BackendChoice::Auto);
    assert!(!entry(&m).built_now);
    let installed = entry(&m).library.clone();
    assert!(entries.iter().any(|e| e.library == installed));
    let models: Vec<_> = std::fs::read_dir(cache.join("models")).unwrap().collect();
    assert_eq!(models.len(), 1);
}

#[test]
fn misuse_panics_in_the_host_with_a_message() {
    let tmp = Temp::new("misuse");
    let cache = tmp.path().join("cache");
    let model = copy_model("teaching/pendulum.gmodel", tmp.path(), commented);
    let m = open_with(&model, &cache, BackendChoice::Compiled);
    let sys = &*m.system;
    let info = sys.info().clone();
    let x = vec![0.1; info.n_inputs()];
    let mut out = vec![0.0; info.full_len(0)];
    let mut s = Scratch::for_system(sys);
    let message = |f: &mut dyn FnMut()| {
        let e = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).expect_err("should panic");
        e.downcast_ref::<String>().cloned().unwrap_or_default()
    };
    let msg = message(&mut || sys.rhs(info.variants.len(), &x, &mut Scratch::default(), &mut out.clone()));
    assert!(msg.contains("no such variant"), "{msg}");
    let msg = message(&mut || sys.full(0, &x[..x.len() - 1], &mut Scratch::default(), &mut out.clone()));
    assert!(msg.contains("input vector too short"), "{msg}");
    let msg = message(&mut || sys.full(0, &x, &mut Scratch::default(), &mut out.clone()[..1]));
    assert!(msg.contains("output buffer too short"), "{msg}");
    // And it still works afterwards.
    sys.full(0, &x, &mut s, &mut out);
    assert!(out.iter().all(|v| v.is_finite()));
}
