//! Hostile inputs: deep and long text, odd bytes, files that are not files.
//! Each must end in located errors (or a model), never in a panic, a stack
//! overflow, a hang or unbounded memory. Every case runs on a 2 MiB thread,
//! the default stack of a spawned thread and of the test harness.

use model_dsl::{CompileError, Severity, compile_path, compile_str};
use std::path::{Path, PathBuf};

/// A valid model: one body turning about N3, with an input torque.
const BASE: &str = "\
newtonian N
bodies A
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
specified T : N*m
mass A = M
inertia A, I1, I1, I1
simprot(N, A, 3, Q)
Q' = U
P_O_AO> = L*A1>
torque(N/A, T*N3>)
";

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
