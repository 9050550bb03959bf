//! Deterministic mutation fuzzing of the whole pipeline (`compile_str`).
//!
//! Every `.gmodel` file under `models/` (read at test time), plus two small
//! seeds for constructs the reference model does not use (loops, ranges,
//! `dircos`, `kindiffs`, particles, point springs, dyadics, locks), is
//! mutated the way people and editors break files: truncation, deleted,
//! duplicated, swapped and joined lines, misspelt names, ASCII garbage, odd
//! Unicode, extreme numbers, deleted brackets, stray keywords. Each mutant must
//! compile without a panic; a rejected one must carry diagnostics whose spans lie
//! inside their file and whose rendering starts each error with
//! `PATH:LINE:COL: error:`; an accepted one must render its summary.
//!
//! Budget: a fixed number of inputs by default (a few seconds in release, so it
//! runs in CI); `GSIM_FUZZ_SECONDS=N` runs for N seconds instead. The seed is
//! fixed (`GSIM_FUZZ_SEED` overrides it), so a failure is reproducible: it is
//! printed, minimised, and written to the temporary folder.

use model_dsl::{CompileError, Severity, compile_str};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Inputs tried when no time budget is given.
const DEFAULT_ITERATIONS: u64 = 3000;
/// The default seed.
const DEFAULT_SEED: u64 = 0x6d6f_6465_6c64_736c;

/// Small models for constructs `golfer6.gmodel` lacks. Each is valid on its
/// own, so that mutations start from something the checker fully walks.
const EXTRA_SEEDS: &[(&str, &str)] = &[
    (
        "chain.gmodel",
        "% A three-link chain built by a loop.
newtonian N
bodies S{3}
points O, TIP
constants L = 0.5 m, M = 1 kg, I : kg*m^2 = 0.02, G = 9.81 m/s^2
coordinates Q{3} = 10 deg
speeds U{3}
specified T{3} : N*m
simprot(N, S1, 3, Q1)
for i = 2:3
  simprot(S{i-1}, S{i}, 3, Q{i})
end
for i = 1:3
  Q{i}' = U{i}
  mass S{i} = M
  inertia S{i}, I, I, 2*I
end
P_O_S1O> = L/2*S11>
P_S1O_S2O> = L/2*S11> + L/2*S21>
P_S2O_S3O> = L/2*S21> + L/2*S31>
P_S3O_TIP> = L/2*S31>
gravity(-G*N2>)
torque(N/S1, T1*N3>)
torque(S1/S2, T2*S13>)
torque(S2/S3, T3*S23>)
lock ELBOW: U2 = 0 held by T2
variant FREE = {}
variant STIFF = {ELBOW}
initial variant FREE
output TIPX = dot(P_O_TIP>, N1>), E = ke() + pe()
parameters heavy: M = 2 kg
",
    ),
    (
        "gimbal.gmodel",
        "newtonian N
bodies B
particles P
points O
constants R = 0.1 m, MB = 1 kg, MP = 0.1 kg, K = 10 N/m, C = 0.5 N*s/m
constants IB1 : kg*m^2 = 0.01, IB2 : kg*m^2 = 0.02, IB3 : kg*m^2 = 0.025
coordinates QA, QB, QC, X : m = 0.05 m
speeds W1, W2, W3, V : m/s
dircos(N, B, body123, QA, QB, QC)
W_B_N> = W1*B1> + W2*B2> + W3*B3>
kindiffs(N, B)
X' = V
mass B = MB, P = MP
inertia B, IB1, IB2, IB3, 0, 0, 0
P_O_BO> = 0>
P_BO_P> = (R + X)*B1>
spring(BO/P, K, R)
damper(BO/P, C)
D>> = inertia(BO)
output I1 = principal(D>>, 1), SPEED = mag(V_P_N>)
",
    ),
];

/// Statement fragments that stress the splitter and the declaration pass.
const FRAGMENTS: &[&str] = &[
    "redefine ",
    "for i = 1:3\n",
    "for j = 0:0\n",
    "end\n",
    "include \"golfer6.gmodel\"\n",
    "include \"nope.gmodel\"\n",
    "newtonian N2\n",
    "frames ",
    "points ",
    "constants ",
    "speeds ",
    "auxiliary ",
    "reactions ",
    "specified ",
    "lock X: ",
    " held by ",
    "variant V = {",
    "initial variant ",
    "output ",
    "parameters p.q: ",
    "constrain C: ",
    "actuator A(",
    "simprot(",
    "dircos(",
    "kindiffs(",
    "force(",
    "torque(",
    "spring(",
    "damper(",
    "gravity(",
    "dot(",
    "cross(",
    "dt(",
    "inertia(",
    "principal(",
    "{1:3}",
    "{i}",
    "{i-1}",
    "{99999999999999999999}",
    "{0-9223372036854775807:9223372036854775807}",
    "'",
    "''",
    "'''",
    ">",
    ">>",
    "0>",
    "\\\n",
    ";",
    ",",
    " % comment\n",
    "\"",
    "^",
    "^-128",
    " m^127*m^127",
    " kg^100/s^-100",
    " N*m/rad",
    " deg",
    "DEGREES ON\n",
    "pi",
    "t",
];

/// Numbers that make arithmetic and conversions interesting.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "0.0",
    "1e308",
    "1e309",
    "1e-320",
    "-1e308",
    "99999999999999999999",
    "9223372036854775807",
    "18446744073709551616",
    "4",
    "127",
    "128",
    "-128",
    "255",
    "1.5",
    ".5",
    "5.",
    "1e",
    "0x10",
    "1_000",
];

/// Characters outside ASCII (multi-byte, zero-width, combining, control).
const UNICODE: &[char] = &[
    'é', 'λ', 'Ω', '°', '€', '≠', '→', '\u{1d714}', '😀', '\u{200b}', '\u{feff}', '\u{301}', '\u{0}', '\u{7f}',
    '\u{85}', '\u{2028}', '\u{fffd}', 'ſ', 'K', 'İ',
];

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("models")
}

/// Every `.gmodel` file under `dir`, subfolders included.
fn model_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            model_files(&path, out);
        } else if path.extension().is_some_and(|x| x == "gmodel") {
            out.push(path);
        }
    }
}

/// The corpus: every model file, then the extra seeds.
fn corpus() -> Vec<(PathBuf, String)> {
    let dir = models_dir();
    let mut files = Vec::new();
    model_files(&dir, &mut files);
    files.sort();
    assert!(!files.is_empty(), "no .gmodel files in {}", dir.display());
    let mut out: Vec<(PathBuf, String)> = files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
            (p, text)
        })
        .collect();
    // The extra seeds live (virtually) beside the models, so `include`
    // fragments resolve against real files.
    out.extend(EXTRA_SEEDS.iter().map(|(name, text)| (dir.join(name), (*text).to_string())));
    out
}

type Rng = Xoshiro256PlusPlus;

/// A random char boundary of `s` in `0..=len`.
fn boundary(rng: &mut Rng, s: &str) -> usize {
    let mut i = rng.random_range(0..=s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Byte ranges of the lines of `s`, each including its newline.
fn lines(s: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, _) in s.match_indices('\n') {
        out.push((start, i + 1));
        start = i + 1;
    }
    if start < s.len() {
        out.push((start, s.len()));
    }
    out
}

/// Byte ranges of the tokens of `s` that satisfy `keep` (maximal runs of
/// identifier characters, or of number characters).
fn tokens(s: &str, is_part: impl Fn(char) -> bool, keep: impl Fn(&str) -> bool) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start: Option<usize> = None;
    for (i, c) in s.char_indices().chain(std::iter::once((s.len(), ' '))) {
        match (start, is_part(c)) {
            (None, true) => start = Some(i),
            (Some(st), false) => {
                if keep(&s[st..i]) {
                    out.push((st, i));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

fn random_ascii(rng: &mut Rng) -> char {
    // Printable ASCII, plus the whitespace the splitter cares about.
    match rng.random_range(0..10) {
        0 => '\n',
        1 => '\t',
        2 => '\r',
        _ => char::from(rng.random_range(0x20u8..0x7f)),
    }
}

fn pick<'a, T>(rng: &mut Rng, items: &'a [T]) -> &'a T {
    &items[rng.random_range(0..items.len())]
}

/// Applies one random mutation to `s`.
fn mutate(rng: &mut Rng, s: &mut String) {
    let ls = lines(s);
    match rng.random_range(0..14) {
        // Truncation at a random character boundary.
        0 => {
            let i = boundary(rng, s);
            s.truncate(i);
        }
        // Delete a line.
        1 if !ls.is_empty() => {
            let (a, b) = *pick(rng, &ls);
            s.replace_range(a..b, "");
        }
        // Duplicate a line (in place or elsewhere).
        2 if !ls.is_empty() => {
            let (a, b) = *pick(rng, &ls);
            let mut line = s[a..b].to_string();
            if !line.ends_with('\n') {
                line.push('\n');
            }
            let (at, _) = *pick(rng, &ls);
            s.insert_str(if rng.random_bool(0.5) { a } else { at }, &line);
        }
        // Swap two lines.
        3 if ls.len() >= 2 => {
            let i = rng.random_range(0..ls.len());
            let j = rng.random_range(0..ls.len());
            let (i, j) = (i.min(j), i.max(j));
            if i != j {
                let (a, b) = ls[i];
                let (c, d) = ls[j];
                let mut li = s[a..b].to_string();
                let mut lj = s[c..d].to_string();
                // Keep the line structure when the last line has no newline.
                if !li.ends_with('\n') {
                    li.push('\n');
                }
                if !lj.ends_with('\n') {
                    lj.push('\n');
                }
                let mut out = String::with_capacity(s.len() + 2);
                out.push_str(&s[..a]);
                out.push_str(&lj);
                out.push_str(&s[b..c]);
                out.push_str(&li);
                out.push_str(&s[d..]);
                *s = out;
            }
        }
        // Misspell a name: change, insert or delete a character.
        4 => {
            let names = tokens(s, |c| c.is_ascii_alphanumeric() || c == '_', |t| t.starts_with(|c: char| c.is_ascii_alphabetic()));
            if names.is_empty() {
                return;
            }
            let (a, b) = *pick(rng, &names);
            let i = rng.random_range(a..b);
            let c = char::from(*pick(rng, b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_"));
            match rng.random_range(0..3) {
                0 => s.replace_range(i..i + 1, &c.to_string()),
                1 => s.insert(i, c),
                _ => {
                    s.remove(i);
                }
            }
        }
        // Random ASCII garbage.
        5 => {
            let at = boundary(rng, s);
            let n = rng.random_range(1..8);
            let junk: String = (0..n).map(|_| random_ascii(rng)).collect();
            s.insert_str(at, &junk);
        }
        // Random Unicode.
        6 => {
            let at = boundary(rng, s);
            let c = if rng.random_bool(0.3) {
                // Any scalar value, not only the listed ones.
                char::from_u32(rng.random_range(0x80u32..0x11_0000)).unwrap_or('\u{fffd}')
            } else {
                *pick(rng, UNICODE)
            };
            s.insert(at, c);
        }
        // Replace a number.
        7 => {
            let nums = tokens(s, |c| c.is_ascii_digit() || c == '.', |t| t.starts_with(|c: char| c.is_ascii_digit()));
            if nums.is_empty() {
                return;
            }
            let (a, b) = *pick(rng, &nums);
            // Only a number that is not the tail of a name (`U10`, `N1>`).
            if a > 0 && s[..a].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_') && rng.random_bool(0.7) {
                return;
            }
            let number = *pick::<&str>(rng, NUMBERS);
            s.replace_range(a..b, number);
        }
        // Delete a bracket.
        8 => {
            let brackets: Vec<usize> = s.match_indices(['(', ')', '[', ']', '{', '}']).map(|(i, _)| i).collect();
            if brackets.is_empty() {
                return;
            }
            let i = *pick(rng, &brackets);
            s.remove(i);
        }
        // Join two lines.
        9 => {
            let nl: Vec<usize> = s.match_indices('\n').map(|(i, _)| i).collect();
            if nl.is_empty() {
                return;
            }
            let i = *pick(rng, &nl);
            s.replace_range(i..i + 1, if rng.random_bool(0.5) { " " } else { "" });
        }
        // A statement fragment somewhere.
        10 | 11 => {
            let at = if rng.random_bool(0.5) && !ls.is_empty() { pick(rng, &ls).0 } else { boundary(rng, s) };
            let fragment = *pick::<&str>(rng, FRAGMENTS);
            s.insert_str(at, fragment);
        }
        // Delete a random span of characters.
        12 => {
            let a = boundary(rng, s);
            let len = rng.random_range(1..40);
            let mut b = (a + len).min(s.len());
            while !s.is_char_boundary(b) {
                b += 1;
            }
            s.replace_range(a..b, "");
        }
        // Replace an operator or separator.
        _ => {
            let ops: Vec<usize> = s.match_indices(['+', '-', '*', '/', '^', '=', ',', ':', '>', '\'']).map(|(i, _)| i).collect();
            if ops.is_empty() {
                return;
            }
            let i = *pick(rng, &ops);
            let r = *pick(rng, &["+", "-", "*", "/", "^", "=", ",", ":", ">", "'", "", "  ", "=="]);
            s.replace_range(i..i + 1, r);
        }
    }
}

/// Checks one input: `Ok(true)` if accepted, `Ok(false)` if rejected
/// properly, `Err` with what is wrong otherwise.
fn check_one(path: &Path, text: &str) -> Result<bool, String> {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let r = compile_str(path, text);
        // Everything a caller does with the result must not panic either.
        let shown = match &r {
            Ok(c) => model_dsl::summary(&c.model),
            Err(e) => e.render(),
        };
        let count = r.as_ref().err().map_or(0, CompileError::error_count);
        (r, shown, count)
    }));
    let (result, shown, count) = match result {
        Ok(x) => x,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "(non-string panic payload)".to_string());
            return Err(format!("panic: {msg}"));
        }
    };
    match result {
        Ok(_) => {
            if !shown.starts_with("model ") {
                return Err(format!("summary does not start with `model `:\n{shown}"));
            }
            Ok(true)
        }
        Err(err) => {
            let rendered = shown;
            let CompileError::Invalid { sources, diagnostics } = &err else {
                return Err(format!("compile_str returned an I/O error: {rendered}"));
            };
            let sorted = diagnostics.sorted();
            let errors: Vec<_> = sorted.iter().filter(|d| d.severity == Severity::Error).collect();
            if errors.is_empty() || count != errors.len() {
                return Err(format!("rejected with {} errors (error_count {count})", errors.len()));
            }
            let nfiles = sources.files().count();
            let mut headers = Vec::new();
            for d in &sorted {
                let spans = std::iter::once((d.span, d.message.as_str())).chain(d.notes.iter().map(|n| (n.span, n.message.as_str())));
                for (span, msg) in spans {
                    if span.file.0 as usize >= nfiles {
                        return Err(format!("span in unknown file {:?}: {msg}", span.file));
                    }
                    let f = sources.file(span.file);
                    if span.start > span.end || span.end as usize > f.text.len() {
                        return Err(format!("span {}..{} outside {} ({} bytes): {msg}", span.start, span.end, f.path.display(), f.text.len()));
                    }
                    if !f.text.is_char_boundary(span.start as usize) || !f.text.is_char_boundary(span.end as usize) {
                        return Err(format!("span {}..{} splits a character: {msg}", span.start, span.end));
                    }
                    if msg.is_empty() {
                        return Err("empty message".into());
                    }
                }
                if d.severity == Severity::Error {
                    let (line, col) = sources.file(d.span.file).line_col(d.span.start as usize);
                    headers.push(format!("{}:{line}:{col}: error: {}", sources.file(d.span.file).path.display(), d.message));
                }
            }
            // The rendering: each error's one-line form, in order, at the start
            // of a line, each followed by its source line and caret line.
            let rendered_lines: Vec<&str> = rendered.lines().collect();
            let mut at = 0;
            for h in &headers {
                let first = h.lines().next().unwrap_or_default();
                match rendered_lines[at..].iter().position(|l| *l == first) {
                    Some(k) => at += k + 1,
                    None => return Err(format!("rendered output lacks `{first}`:\n{rendered}")),
                }
                // Messages are one line, so the excerpt follows directly
                // (unless the file is empty, where there is nothing to show).
                let file_empty = rendered_lines.get(at).is_none_or(|l| !l.contains(" | "));
                if !file_empty {
                    let caret = rendered_lines.get(at + 1).copied().unwrap_or_default();
                    if !caret.contains('^') {
                        return Err(format!("no caret line after `{first}`:\n{rendered}"));
                    }
                }
            }
            for l in &rendered_lines {
                // Every line is a header, a note, or an excerpt line.
                let excerpt = l.split_once(" | ").is_some_and(|(g, _)| g.trim().chars().all(|c| c.is_ascii_digit()))
                    || l.trim_end().ends_with(" |");
                let header = l.contains(": error: ") || l.contains(": note: ");
                if !excerpt && !header {
                    return Err(format!("unexpected rendered line `{l}`:\n{rendered}"));
                }
            }
            Ok(false)
        }
    }
}

/// Greedy line-then-character minimisation of a failing input.
fn minimise(path: &Path, text: &str, failure: &str) -> String {
    let same = |t: &str| check_one(path, t).err().is_some_and(|e| e.split(':').next() == failure.split(':').next());
    let mut cur = text.to_string();
    let mut changed = true;
    while changed {
        changed = false;
        let ls = lines(&cur);
        for &(a, b) in ls.iter().rev() {
            let mut t = cur.clone();
            t.replace_range(a..b, "");
            if same(&t) {
                cur = t;
                changed = true;
            }
        }
    }
    let mut i = 0;
    while i < cur.len() {
        if cur.is_char_boundary(i) {
            let mut t = cur.clone();
            t.remove(i);
            if same(&t) {
                cur = t;
                continue;
            }
        }
        i += 1;
    }
    cur
}

fn env_u64(name: &str) -> Option<u64> {
    let v = std::env::var(name).ok()?;
    let v = v.trim();
    let parsed = match v.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => v.parse(),
    };
    Some(parsed.unwrap_or_else(|_| panic!("{name} must be a number, found `{v}`")))
}

#[test]
fn mutants_never_panic_and_errors_are_located() {
    let seed = env_u64("GSIM_FUZZ_SEED").unwrap_or(DEFAULT_SEED);
    let deadline = env_u64("GSIM_FUZZ_SECONDS").map(|s| Instant::now() + Duration::from_secs(s));
    let corpus = corpus();
    // Every seed itself must compile: otherwise the mutants test nothing new.
    for (path, text) in &corpus {
        if let Err(e) = compile_str(path, text) {
            panic!("seed {} does not compile:\n{}", path.display(), e.render());
        }
    }
    let mut rng = Rng::seed_from_u64(seed);
    let started = Instant::now();
    let mut tried: u64 = 0;
    let mut accepted: u64 = 0;
    let mut failures: Vec<(PathBuf, String, String)> = Vec::new();
    loop {
        match deadline {
            Some(d) if Instant::now() >= d => break,
            None if tried >= DEFAULT_ITERATIONS => break,
            _ => {}
        }
        let (path, seed_text) = &corpus[rng.random_range(0..corpus.len())];
        let mut text = seed_text.clone();
        // Mostly one or two mutations, sometimes a pile of them.
        let n = if rng.random_bool(0.1) { rng.random_range(5..30) } else { rng.random_range(1..4) };
        for _ in 0..n {
            mutate(&mut rng, &mut text);
        }
        tried += 1;
        match check_one(path, &text) {
            Ok(ok) => accepted += u64::from(ok),
            Err(why) => {
                if failures.len() < 5 {
                    failures.push((path.clone(), text, why));
                }
            }
        }
    }
    eprintln!(
        "fuzz: {tried} inputs tried ({accepted} accepted) in {:.1} s, seed {seed:#x}, {} failing",
        started.elapsed().as_secs_f64(),
        failures.len()
    );
    if failures.is_empty() {
        return;
    }
    let mut report = String::new();
    for (k, (path, text, why)) in failures.iter().enumerate() {
        let small = minimise(path, text, why);
        let out = std::env::temp_dir().join(format!("gsim-fuzz-{}-{k}.gmodel", std::process::id()));
        let _ = std::fs::write(&out, text);
        report.push_str(&format!(
            "\n--- failure {k} ({}), full input in {}:\n{why}\nminimised input:\n{small:?}\n",
            path.display(),
            out.display()
        ));
    }
    panic!("{} fuzz failures:{report}", failures.len());
}

/// The valid model the hostile cases below extend or corrupt.
use crate::common::ONE_BODY as HOSTILE_BASE;

/// A deep expression: nesting of random kinds, sometimes past the limit.
fn deep_expr(rng: &mut Rng) -> String {
    let depth = if rng.random_bool(0.3) { rng.random_range(60..3000) } else { rng.random_range(1..70) };
    let mut open = String::new();
    let mut close = Vec::new();
    for _ in 0..depth {
        let (o, c) = *pick(rng, &[("(", ")"), ("sin(", ")"), ("-", ""), ("+ -", ""), ("2^", ""), ("dot(N1>, N1>*", ")"), ("abs(", ")"), ("(1 + ", ")"), ("[", "]")]);
        open.push_str(o);
        close.push(c);
    }
    close.reverse();
    let inner = *pick(rng, &["Q", "U*1 s", "L/(1 m)", "0", "2"]);
    format!("output K = {open}{inner}{}", close.concat())
}

/// A long flat expression: up to tens of thousands of operands.
fn long_expr(rng: &mut Rng) -> String {
    let n = if rng.random_bool(0.2) { rng.random_range(1000..30_000) } else { rng.random_range(2..300) };
    let mut s = String::from("output K = Q");
    for _ in 0..n {
        const OPS: &[&str] = &[" + ", " - ", "*", "/", " + -"];
        const OPERANDS: &[&str] = &["Q", "U*1 s", "L/(1 m)", "2", "(Q + 1)", "dot(A1>, N1>)"];
        let (op, operand) = (OPS[rng.random_range(0..OPS.len())], OPERANDS[rng.random_range(0..OPERANDS.len())]);
        s.push_str(op);
        s.push_str(operand);
    }
    s
}

/// Nested `for` blocks, sometimes past the limit.
fn deep_for(rng: &mut Rng) -> String {
    let depth = if rng.random_bool(0.3) { rng.random_range(60..5000) } else { rng.random_range(1..64) };
    let mut s = String::new();
    for k in 0..depth {
        s.push_str(&format!("for v{k} = 1:{}\n", rng.random_range(1..3)));
    }
    s.push_str("X{v0} = 1\n");
    s.push_str(&"end\n".repeat(if rng.random_bool(0.9) { depth } else { rng.random_range(0..depth + 2) }));
    s
}

/// The base model with hostile bytes spliced in: NUL, CR, BOM, non-ASCII,
/// control characters, and bytes that are not UTF-8.
fn hostile_bytes(rng: &mut Rng) -> Vec<u8> {
    let mut bytes = format!("{HOSTILE_BASE}output K = 2*Q\n").into_bytes();
    let inserts: &[&[u8]] = &[
        b"\0", b"\r", b"\r\n", "\u{feff}".as_bytes(), "\u{41e}".as_bytes(), "é".as_bytes(), "\u{2028}".as_bytes(),
        "\u{202e}".as_bytes(), b"\x1b[31m", b"\x07", b"\xff", b"\xc3", b"\xed\xa0\x80", b"\xf0\x9f", "\u{2212}".as_bytes(),
    ];
    for _ in 0..rng.random_range(1..6) {
        let at = rng.random_range(0..=bytes.len());
        let ins = *pick(rng, inserts);
        bytes.splice(at..at, ins.iter().copied());
    }
    if rng.random_bool(0.2) {
        // Every line end a lone CR.
        bytes = bytes.into_iter().map(|b| if b == b'\n' { b'\r' } else { b }).collect();
    }
    bytes
}

/// Checks one file on a 2 MiB thread within `limit`: no panic, no hang, and
/// a rejected model's errors located (`PATH:LINE:COL: error:`).
fn check_hostile_file(path: &Path, limit: Duration) -> Result<(), String> {
    let p = path.to_path_buf();
    let (tx, rx) = std::sync::mpsc::channel();
    let started = Instant::now();
    std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| match model_dsl::compile_path(&p) {
                Ok(c) => Ok(c.warnings.render(&c.sources)),
                Err(e) => Err((matches!(e, CompileError::Io(_)), e.render())),
            }));
            let _ = tx.send(r);
        })
        .map_err(|e| format!("spawn: {e}"))?;
    let r = rx.recv_timeout(limit).map_err(|_| format!("no answer within {limit:?}"))?;
    let r = r.map_err(|_| "panic".to_string())?;
    if started.elapsed() > limit {
        return Err(format!("took {:?}", started.elapsed()));
    }
    let prefix = format!("{}:", path.display());
    match r {
        Ok(_) => Ok(()),
        Err((true, m)) => Err(format!("an I/O error for a readable file: {m}")),
        Err((false, rendered)) => {
            let errors: Vec<&str> = rendered.lines().filter(|l| l.contains(": error: ")).collect();
            if errors.is_empty() {
                return Err(format!("rejected without an error:\n{rendered}"));
            }
            for e in errors {
                let located = e.strip_prefix(&prefix).and_then(|rest| {
                    let mut it = rest.splitn(3, ':');
                    let line = it.next()?.parse::<usize>().ok()?;
                    let col = it.next()?.parse::<usize>().ok()?;
                    (line > 0 && col > 0 && it.next()?.starts_with(" error: ")).then_some(())
                });
                if located.is_none() {
                    return Err(format!("not located: `{e}`"));
                }
            }
            if rendered.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
                return Err(format!("raw control character in:\n{rendered:?}"));
            }
            Ok(())
        }
    }
}

/// Deep and long expressions, deep `for` nests and hostile bytes (the
/// generators above), each checked on a 2 MiB stack: no panic, no stack
/// overflow, a located error when rejected, an answer within a time bound.
/// 48 cases by default with a fixed seed; `PROPTEST_CASES=N` runs N (and
/// `GSIM_FUZZ_SEED` picks another seed).
#[test]
fn hostile_inputs_end_in_located_errors_in_bounded_time() {
    let cases = env_u64("PROPTEST_CASES").unwrap_or(48);
    let seed = env_u64("GSIM_FUZZ_SEED").unwrap_or(DEFAULT_SEED);
    let mut rng = Rng::seed_from_u64(seed ^ 0x686f_7374);
    let dir = std::env::temp_dir().join(format!("gsim-hostile-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    // Generous for debug builds on a loaded machine; release takes a fraction.
    let limit = Duration::from_secs(30);
    let mut failures = Vec::new();
    for case in 0..cases {
        let kind = case % 4;
        let bytes = match kind {
            0 => format!("{HOSTILE_BASE}{}\n", deep_expr(&mut rng)).into_bytes(),
            1 => format!("{HOSTILE_BASE}{}\n", long_expr(&mut rng)).into_bytes(),
            2 => format!("{HOSTILE_BASE}{}", deep_for(&mut rng)).into_bytes(),
            _ => hostile_bytes(&mut rng),
        };
        let path = dir.join(format!("case{case}.gmodel"));
        std::fs::write(&path, &bytes).expect("write case");
        if let Err(why) = check_hostile_file(&path, limit) {
            failures.push(format!("case {case} (kind {kind}, kept in {}): {why}", path.display()));
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
    if failures.is_empty() {
        let _ = std::fs::remove_dir(&dir);
    }
    assert!(failures.is_empty(), "seed {seed:#x}:\n{}", failures.join("\n"));
}
