//! Hostile inputs: deep and long text, odd bytes, files that are not files.
//! Each must end in located errors (or a model), never in a panic, a stack
//! overflow, a hang or unbounded memory. Every case runs on a 2 MiB thread,
//! the default stack of a spawned thread and of the test harness.

use model_dsl::{CompileError, compile_path, compile_str};
use std::path::{Path, PathBuf};

/// A valid model: one body turning about N3, with an input torque.
use crate::common::ONE_BODY as BASE;

/// Runs `f` on a thread with a 2 MiB stack.
fn small_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::Builder::new().stack_size(2 << 20).spawn(f).expect("spawn").join().expect("no panic")
}

/// Compiles `text` on a small stack; the rendered errors (or `Ok` warnings).
fn compile(text: String) -> Result<String, String> {
    small_stack(move || match compile_str(Path::new("m.gmodel"), &text) {
        Ok(c) => Ok(c.warnings.render(&c.sources)),
        Err(e) => Err(e.render()),
    })
}

fn model(extra: &str) -> String {
    format!("{BASE}{extra}\n")
}

/// The first error line, which must be located.
fn first_error(r: &str) -> &str {
    let line = r.lines().find(|l| l.contains(": error: ")).unwrap_or_else(|| panic!("no error in:\n{r}"));
    assert!(line.starts_with("m.gmodel:"), "not located: {line}");
    line
}

#[test]
fn long_flat_sums_and_products_check() {
    // The generated N-segment shaft sums of golfer-shaft models, and more.
    let sum = vec!["Q"; 100_000].join("+");
    compile(model(&format!("output K = {sum}"))).unwrap_or_else(|e| panic!("100000 terms: {e}"));
    let n = 5_000;
    let mixed: String = (0..n).map(|k| if k % 3 == 1 { "-Q" } else { "+U*1 s" }).collect();
    compile(model(&format!("output K = Q{mixed}"))).unwrap_or_else(|e| panic!("{n} terms: {e}"));
    let prod = vec!["Q"; n].join("*");
    compile(model(&format!("output K = {prod}"))).unwrap_or_else(|e| panic!("{n} factors: {e}"));
    let vsum = vec!["L*A1>"; n].join(" - ");
    compile(model(&format!("output K = dot({vsum}, N1>)"))).unwrap_or_else(|e| panic!("{n} vectors: {e}"));
    let vprod: String = (0..n).map(|k| if k % 2 == 0 { "*Q" } else { "/2" }).collect();
    compile(model(&format!("output K = dot(L{vprod}*A1>*Q{vprod}, N1>)"))).unwrap_or_else(|e| panic!("{n} scaled: {e}"));
}

#[test]
fn errors_inside_long_chains_are_located() {
    let mut terms = vec!["Q"; 10_000];
    terms[7_000] = "L";
    let r = compile(model(&format!("output K = {}", terms.join(" + ")))).unwrap_err();
    assert!(first_error(&r).contains("units don't match"), "{r}");
    let r = compile(model(&format!("output K = {} * A1> * N1>", vec!["Q"; 1000].join(" * ")))).unwrap_err();
    assert!(first_error(&r).contains("cannot multiply two vectors"), "{r}");
}

#[test]
fn deep_nesting_is_a_located_error() {
    let n = 10_000;
    let cases = [
        ("parentheses", format!("output K = {}Q{}", "(".repeat(7_000), ")".repeat(7_000))),
        ("unary minus", format!("output K = {}Q", "-".repeat(30_000))),
        ("unary signs", format!("output K = {}Q", "- + ".repeat(n))),
        ("power chain", format!("output K = Q{}", "^Q".repeat(n))),
        ("calls", format!("output K = {}Q{}", "sin(".repeat(n), ")".repeat(n))),
        ("matrices", format!("dircos(N, A, {}1{})", "[".repeat(n), "]".repeat(n))),
        ("name braces", format!("X{}1{} = 1", "{".repeat(n), "}".repeat(n))),
        ("unclosed", format!("output K = {}", "(".repeat(n))),
        ("mixed", format!("output K = {}Q{}", "-(".repeat(n), ")".repeat(n))),
        ("for header", format!("for i = {}1{}:2\nend", "(".repeat(n), ")".repeat(n))),
        ("loop bounds", format!("for i = 1:{}\nend", vec!["1"; n].join("+"))),
    ];
    for (what, extra) in cases {
        let r = compile(model(&extra)).expect_err(what);
        let line = first_error(&r);
        assert!(line.contains("nested too deeply (more than 64 levels)") || line.contains("too long"), "{what}: {line}");
        assert!(r.matches(": error: ").count() <= 3, "{what}: a cascade:\n{r}");
    }
}

#[test]
fn deep_for_nests_are_a_located_error() {
    let n = 10_000;
    let loops: String = (0..n).map(|k| format!("for v{k} = 1:1\n")).collect();
    let text = model(&format!("{loops}X = 1\n{}", "end\n".repeat(n)));
    let r = compile(text).unwrap_err();
    first_error(&r);
    assert!(r.contains("m.gmodel:78:1: error: nested too deeply (more than 64 levels)"), "{r}");
    assert_eq!(r.matches(": error: ").count(), 1, "{r}");
}

#[test]
fn nesting_up_to_the_limit_checks() {
    // 64 levels of each kind (the limit) on a 2 MiB stack, dropped
    // afterwards: parsing, lowering and dropping stay inside it.
    let n = 64;
    let cases = [
        format!("output K = {}Q{}", "(".repeat(n), ")".repeat(n)),
        format!("output K = {}Q{}", "sin(".repeat(n), ")".repeat(n)),
        format!("output K = {}Q", "-".repeat(n)),
        format!("output K = {}Q{}", "-(".repeat(n / 2), ")".repeat(n / 2)),
        format!("output K = {}Q{}", "dot(N1>, N1>*".repeat(n), ")".repeat(n)),
        format!("output K = {}Q{}", "atan2(1, ".repeat(n), ")".repeat(n)),
        format!("output K = Q{}", "^1".repeat(n)),
        // The deepest loops around the deepest expression.
        format!(
            "{}output K{{v63}} = {}Q{}\n{}",
            (0..n).map(|k| format!("for v{k} = 1:1\n")).collect::<String>(),
            "dot(N1>, N1>*".repeat(n),
            ")".repeat(n),
            "end\n".repeat(n)
        ),
    ];
    for extra in cases {
        let head: String = extra.chars().take(30).collect();
        compile(model(&extra)).unwrap_or_else(|e| panic!("{head}...: {}", e.lines().next().unwrap_or_default()));
    }
    // Not a direction cosine matrix, but nested as deep as allowed.
    let r = compile(model(&format!("dircos(N, A, {}1{})", "[".repeat(n - 1), "]".repeat(n - 1)))).unwrap_err();
    assert!(!r.contains("nested too deeply"), "{r}");
}

/// A scratch folder, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let p = std::env::temp_dir().join(format!("gsim-hostile-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("scratch folder");
        Scratch(p)
    }

    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).expect("write");
        p
    }

    fn fifo(&self, name: &str) -> Option<PathBuf> {
        let p = self.0.join(name);
        let ok = std::process::Command::new("mkfifo").arg(&p).status().is_ok_and(|s| s.success());
        ok.then_some(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `compile_path` on a small stack, failing the test instead of hanging.
fn compile_file(path: &Path) -> Result<String, CompileError> {
    let path = path.to_path_buf();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(move || {
            let r = compile_path(&path).map(|c| c.warnings.render(&c.sources));
            let _ = tx.send(r);
        })
        .expect("spawn");
    rx.recv_timeout(std::time::Duration::from_secs(20)).expect("compile_path returned within 20 s")
}

fn rendered(r: Result<String, CompileError>) -> String {
    match r {
        Ok(w) => panic!("accepted:\n{w}"),
        Err(e) => e.render(),
    }
}

#[test]
fn includes_are_regular_relative_gmodel_files() {
    let dir = Scratch::new("includes");
    let secret = dir.write("secret.txt", "root:x:0:0:SECRET-CONTENT\n");
    let cases: Vec<(String, &str)> = vec![
        ("/dev/zero".into(), "include paths must be relative"),
        ("/etc/passwd".into(), "include paths must be relative"),
        ("../../../../../../../../etc/passwd".into(), "only `.gmodel` files"),
        ("secret.txt".into(), "only `.gmodel` files"),
        ("".into(), "the file name is empty"),
    ];
    for (rel, want) in cases {
        let root = dir.write("m.gmodel", format!("{BASE}include \"{rel}\"\n"));
        let r = rendered(compile_file(&root));
        assert!(r.contains(&format!("m.gmodel:14:1: error: cannot include `{rel}`: {want}")), "{rel}: {r}");
        assert!(!r.contains("SECRET") && !r.contains("root:"), "{r}");
    }
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&secret, dir.0.join("link.gmodel")).expect("symlink");
        std::os::unix::fs::symlink("/dev/zero", dir.0.join("zero.gmodel")).expect("symlink");
        for rel in ["link.gmodel", "zero.gmodel"] {
            let root = dir.write("m.gmodel", format!("{BASE}include \"{rel}\"\n"));
            let r = rendered(compile_file(&root));
            assert!(r.contains("links to a file that is not a `.gmodel` file"), "{r}");
            assert!(!r.contains("SECRET"), "{r}");
        }
    }
    // `..` stays allowed: models include `../golfer6.gmodel`.
    std::fs::create_dir_all(dir.0.join("sub")).expect("sub");
    dir.write("lib.gmodel", "output EXTRA = 2*Q\n");
    let root = dir.write("sub/m.gmodel", format!("{BASE}include \"../lib.gmodel\"\n"));
    compile_file(&root).unwrap_or_else(|e| panic!("{}", e.render()));
}

#[test]
fn fifos_and_devices_are_refused_without_blocking() {
    let dir = Scratch::new("fifo");
    assert!(compile_file(Path::new("/dev/zero")).unwrap_err().render().contains("not a regular file"));
    assert!(compile_file(&dir.0).unwrap_err().render().contains("is a folder"));
    let Some(fifo) = dir.fifo("pipe.gmodel") else {
        eprintln!("no mkfifo here; FIFO cases skipped");
        return;
    };
    let r = compile_file(&fifo).unwrap_err().render();
    assert!(r.contains("not a regular file"), "{r}");
    let root = dir.write("m.gmodel", format!("{BASE}include \"pipe.gmodel\"\n"));
    let r = rendered(compile_file(&root));
    assert!(r.contains("m.gmodel:14:1: error: cannot include `pipe.gmodel`: is not a regular file"), "{r}");
}

#[test]
fn sizes_are_limited() {
    let dir = Scratch::new("sizes");
    let big = format!("{BASE}{}", "% padding padding padding padding padding padding padding\n".repeat(300_000));
    assert!(big.len() as u64 > model_dsl::limits::MAX_FILE_BYTES);
    let root = dir.write("big.gmodel", &big);
    let r = compile_file(&root).unwrap_err().render();
    assert!(r.contains("big.gmodel: too large") && r.contains("at most 16 MiB"), "{r}");
    let r = compile(big).unwrap_err();
    assert!(first_error(&r).contains("the model is too large"), "{r}");
    // Several files, each under the limit, together over the model's limit.
    let part = "% padding padding padding padding padding padding padding\n".repeat(100_000);
    for k in 0..3 {
        dir.write(&format!("p{k}.gmodel"), &part);
    }
    let root = dir.write("m.gmodel", format!("{BASE}include \"p0.gmodel\"\ninclude \"p1.gmodel\"\ninclude \"p2.gmodel\"\n"));
    let r = rendered(compile_file(&root));
    assert!(r.contains("m.gmodel:16:1: error: cannot include `p2.gmodel`: too large") && r.contains("together"), "{r}");
}

#[test]
fn odd_bytes_get_located_readable_errors() {
    let dir = Scratch::new("bytes");
    // Invalid UTF-8: where, not only the offset.
    let mut bytes = BASE.as_bytes().to_vec();
    bytes.extend_from_slice(b"X = 1\nY = \xff2\n");
    let root = dir.write("m.gmodel", &bytes);
    let r = rendered(compile_file(&root));
    assert!(r.starts_with(&format!("{}:15:5: error: not UTF-8 text (invalid byte 0xFF at offset", root.display())), "{r}");
    dir.write("inc.gmodel", b"X = 1\n\n  Y = \xc3\x28\n");
    let root = dir.write("m.gmodel", format!("{BASE}include \"inc.gmodel\"\n"));
    let r = rendered(compile_file(&root));
    assert!(r.contains("inc.gmodel:3:7: error: not UTF-8 text (invalid byte 0xC3"), "{r}");
    assert_eq!(r.matches(": error: ").count(), 1, "{r}");
    // CR-only line ends (classic Mac OS) are line ends.
    let cr = format!("{BASE}output K = 2*Q\n").replace('\n', "\r");
    compile(cr).unwrap_or_else(|e| panic!("CR-only: {e}"));
    let crlf = format!("{BASE}output K = 2*Q\n").replace('\n', "\r\n");
    compile(crlf).unwrap_or_else(|e| panic!("CRLF: {e}"));
    // A byte order mark is still accepted.
    compile(format!("\u{feff}{BASE}")).unwrap_or_else(|e| panic!("BOM: {e}"));
    // NUL and other control characters are escaped wherever text is echoed.
    for bad in ["X = 1\u{0}2", "X = \u{1b}[31m", "include \"a\u{0}\u{1b}.gmodel\"", "X = Q +\u{7}"] {
        let r = compile(model(bad)).unwrap_err();
        first_error(&r);
        assert!(!r.chars().any(|c| c.is_control() && c != '\n' && c != '\t'), "raw control character in:\n{r:?}");
        assert!(r.contains("\\u{"), "{r}");
    }
    // A look-alike letter: named, with its code point, and one error.
    let r = compile(model("P_O_ОD> = L*A1>\npoints OD")).unwrap_err();
    assert!(first_error(&r).contains("non-ASCII character `О` (U+041E CYRILLIC CAPITAL LETTER O), which looks like `O`"), "{r}");
    assert_eq!(r.matches(": error: ").count(), 1, "{r}");
    let r = compile(model("output K = Q\u{2212}1")).unwrap_err();
    assert!(first_error(&r).contains("U+2212 MINUS SIGN"), "{r}");
}

/// The warnings of a model that checks.
fn warnings(text: String) -> String {
    compile(text).unwrap_or_else(|e| panic!("rejected:\n{e}"))
}

#[test]
fn unused_definitions_warn_and_kinematic_look_alikes_say_so() {
    let base = format!("{BASE}points P\nP_O_P> = L*A1>\n");
    // Autolev spellings that would silently do nothing.
    let w = warnings(format!("{base}v_P_N> = U*L*A2>\n"));
    assert!(w.contains("m.gmodel:16:1: warning: `v_P_N>` is defined but never used; did you mean `V_P_N>`?"), "{w}");
    let w = warnings(format!("{base}FORCE_P> = 2 N*N1>\n"));
    assert!(w.contains("warning: `FORCE_P>` is defined but never used; `FORCE_P>` is Autolev's way to apply a load") && w.contains("`force(P, ...)`"), "{w}");
    let w = warnings(format!("{base}torque_A> = 2 N*m*N3>\n"));
    assert!(w.contains("write `torque(A, ...)`"), "{w}");
    let w = warnings(format!("{base}V_PX_N> = U*L*A2>\n"));
    assert!(w.contains("`V_X_Y>` is kinematic only when X is a point and Y a frame"), "{w}");
    let w = warnings(format!("{base}w_a_n> = U*N3>\n"));
    assert!(w.contains("did you mean `W_A_N>`?"), "{w}");
    let w = warnings(format!("{base}q = 2\n"));
    assert!(w.contains("warning: `q` is defined but never used; `Q` is a coordinate"), "{w}");
    let w = warnings(format!("{base}D>> = outer(N1>, N1>)\n"));
    assert!(w.contains("warning: `D>>` is defined but never used"), "{w}");
    // Used, directly or through another definition: no warning.
    let w = warnings(format!("{base}R> = L*A1>\nS = 2*dot(R>, N1>)\noutput K = S\n"));
    assert!(w.is_empty(), "{w}");
    // The right case is a given velocity, not a named vector.
    let w = warnings(format!("{base}V_P_N> = U*L*A2>\n"));
    assert!(w.is_empty(), "{w}");
}

#[test]
fn shipped_models_check_without_warnings() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    let mut dirs = vec![root.join("models")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).expect("models folder") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "gmodel") {
                files.push(p);
            }
        }
    }
    // The fixtures include `golfer6.gmodel` from beside them, as the tests
    // that use them arrange.
    let dir = Scratch::new("fixtures");
    std::fs::copy(root.join("models/golfer6.gmodel"), dir.0.join("golfer6.gmodel")).expect("copy");
    for fixture in ["trailarm/golfer-trailarm.gmodel", "legs/golfer-legs.gmodel"] {
        let src = root.join("tests/fixtures").join(fixture);
        let to = dir.0.join(src.file_name().expect("name"));
        std::fs::copy(&src, &to).expect("copy");
        files.push(to);
    }
    assert!(files.len() > 10, "{files:?}");
    for f in files {
        match compile_file(&f) {
            Ok(w) => assert!(w.is_empty(), "{}:\n{w}", f.display()),
            Err(e) => panic!("{}", e.render()),
        }
    }
}

#[test]
fn inputs_in_kinematics_are_rejected_where_written() {
    let base = format!("{BASE}points P\n");
    let cases = [
        ("P_O_P> = T/(1 N*m)*L*A1>", "a position cannot depend on input `T`"),
        ("P_O_P> = L*A1>\nV_P_N> = T/(1 N*m)*L*A2>/(1 s)", "a velocity cannot depend on input `T`"),
        ("frames B\nsimprot(A, B, 1, T/(1 N*m))\nP_O_P> = L*B1>", "an orientation angle cannot depend on input `T`"),
        ("P_O_P> = L*A1>\nconstrain C: dot(P_O_P>, N1>)*T/(1 N*m) = 0 m", "a constraint cannot depend on input `T`"),
        ("X = T/(1 N*m*s)\nP_O_P> = L*A1>\nW_A_N> = X*N3>", "an angular velocity cannot depend on input `T`"),
    ];
    for (extra, want) in cases {
        let r = compile(format!("{base}{extra}\n")).unwrap_err();
        let line = first_error(&r);
        assert!(line.contains(want) && line.contains("specified inputs may appear only in loads"), "{extra}: {r}");
    }
    // In a load it is what an input is for.
    warnings(format!("{base}P_O_P> = L*A1>\nforce(P, T/(1 m)*N1>)\n"));
}

#[test]
fn long_chains_of_definitions_check() {
    // A generated N-segment model defines each segment from the last.
    let n = 3000;
    let text = model(&format!(
        "X0 = Q\nR0> = L*A1>\nfor i = 1:{n}\n  X{{i}} = X{{i-1}} + Q\n  R{{i}}> = R{{i-1}}> + L*A1>\nend\noutput K = X{n} + dot(R{n}>, N1>)/(1 m)"
    ));
    compile(text).unwrap_or_else(|e| panic!("{}", e.lines().next().unwrap_or_default()));
    // And a cycle as long is an error, not an overflow.
    let text = model(&format!("for i = 1:{n}\n  X{{i}} = X{{i-1}} + Q\nend\nX0 = X{n}\noutput K = X0"));
    let r = compile(text).unwrap_err();
    assert!(first_error(&r).contains("in terms of itself") || first_error(&r).contains("too deeply"), "{r}");
}
