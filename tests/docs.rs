//! The documentation cannot drift from the repository.
//!
//! - A fenced code block preceded, on the line just above its opening
//!   fence, by `<!-- file: PATH -->` must be the text of the file `PATH`
//!   (relative to the repository root), character for character; one preceded
//!   by `<!-- excerpt: PATH -->` must be consecutive whole lines of it. The
//!   tutorial `docs/adding-a-segment.md` shows its model and scenarios this
//!   way, so they are the fixtures that `sim-runtime/cli/tests/own_model.rs`
//!   runs.
//! - Every `gsim SUBCOMMAND --option ...` the documents show, in a command
//!   line (`$ ...` in a `console` block, any line of a `sh` block) or in
//!   inline code, names a subcommand of the `gsim` binary and options it
//!   takes. The subcommands and their options are read from the binary's
//!   argument definitions (`enum Command` in `sim-runtime/cli/src`), as clap
//!   derives them: variant `Simulate` is `simulate`, field `t_end` is
//!   `--t-end`, `#[command(flatten)]` brings in another struct's options.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The documents checked: every Markdown file of `docs/`.
fn documents() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(root().join("docs")).expect("docs folder") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "md") {
            let name = format!("docs/{}", p.file_name().unwrap().to_string_lossy());
            out.push((name, std::fs::read_to_string(&p).expect("readable")));
        }
    }
    out.sort();
    assert!(out.iter().any(|(n, _)| n == TUTORIAL), "{TUTORIAL} is missing");
    out
}

const TUTORIAL: &str = "docs/adding-a-segment.md";

/// Files the tutorial must show whole: the fixtures its workflow runs.
const TUTORIAL_FILES: &[&str] = &[
    "tests/fixtures/trailarm/golfer-trailarm.gmodel",
    "tests/fixtures/trailarm/trailarm.swing.json",
    "tests/fixtures/legs/legs.swing.json",
];

/// A fenced code block of a Markdown text.
#[derive(Debug)]
struct Block {
    /// The info string after the opening fence (`console`, `sh`, ...).
    info: String,
    /// 1-based line of the opening fence.
    line: usize,
    /// The lines between the fences.
    lines: Vec<String>,
    /// `(kind, path)` of a `<!-- kind: path -->` line just above the fence.
    marker: Option<(String, String)>,
}

/// A `<!-- file: PATH -->` or `<!-- excerpt: PATH -->` line.
fn marker(line: &str) -> Option<(String, String)> {
    let inner = line.trim().strip_prefix("<!--")?.strip_suffix("-->")?.trim();
    let (kind, path) = inner.split_once(':')?;
    let kind = kind.trim();
    (kind == "file" || kind == "excerpt").then(|| (kind.to_string(), path.trim().to_string()))
}

/// The fenced blocks of `text`, and the problems of its markers (a marker
/// not followed by a fence, a fence never closed).
fn blocks(text: &str) -> (Vec<Block>, Vec<String>) {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut problems = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i];
        let t = l.trim_start();
        let fence_len = t.chars().take_while(|&c| c == '`').count();
        if fence_len >= 3 {
            let info = t[fence_len..].trim().to_string();
            let marker = i.checked_sub(1).and_then(|j| marker(lines[j]));
            let start = i;
            let mut body = Vec::new();
            i += 1;
            let mut closed = false;
            while i < lines.len() {
                let c = lines[i].trim();
                if c.len() >= fence_len && c.chars().all(|ch| ch == '`') {
                    closed = true;
                    break;
                }
                body.push(lines[i].to_string());
                i += 1;
            }
            if !closed {
                problems.push(format!("line {}: a code block is never closed", start + 1));
            }
            out.push(Block { info, line: start + 1, lines: body, marker });
        } else if marker(l).is_some() {
            let next_is_fence = lines.get(i + 1).is_some_and(|n| n.trim_start().starts_with("```"));
            if !next_is_fence {
                problems.push(format!("line {}: `{}` is not followed by a code block on the next line", i + 1, l.trim()));
            }
        }
        i += 1;
    }
    (out, problems)
}

/// Checks every marked block of `doc` (named `name`) against the files
/// `read` gives by repository path; the problems found.
fn check_marked(name: &str, doc: &str, read: &dyn Fn(&str) -> Option<String>) -> Vec<String> {
    let (blocks, mut problems) = blocks(doc);
    for b in &blocks {
        let Some((kind, path)) = &b.marker else { continue };
        let at = format!("{name}:{}", b.line);
        let Some(file) = read(path) else {
            problems.push(format!("{at}: `{path}` is not a file of the repository"));
            continue;
        };
        let file_lines: Vec<&str> = file.lines().collect();
        if kind == "file" {
            let mut shown = b.lines.join("\n");
            if !b.lines.is_empty() {
                shown.push('\n');
            }
            if shown != file {
                let first = (0..b.lines.len().max(file_lines.len()))
                    .find(|&k| b.lines.get(k).map(String::as_str) != file_lines.get(k).copied())
                    .unwrap_or(b.lines.len());
                problems.push(format!(
                    "{at}: the block is not the text of `{path}`: first difference at its line {} (shown {:?}, file {:?}){}",
                    first + 1,
                    b.lines.get(first).map(String::as_str).unwrap_or("<end of block>"),
                    file_lines.get(first).copied().unwrap_or("<end of file>"),
                    if first == b.lines.len() && first == file_lines.len() { " (the file's last line has no newline, or a line ends differently)" } else { "" },
                ));
            }
        } else {
            let n = b.lines.len();
            let found = n > 0 && file_lines.windows(n).any(|w| w.iter().zip(&b.lines).all(|(a, b)| *a == b.as_str()));
            if !found {
                problems.push(format!("{at}: the block is not consecutive lines of `{path}`"));
            }
        }
    }
    problems
}

fn read_repo_file(path: &str) -> Option<String> {
    std::fs::read_to_string(root().join(path)).ok()
}

#[test]
fn the_blocks_marked_as_files_are_those_files() {
    let mut problems = Vec::new();
    for (name, doc) in documents() {
        problems.extend(check_marked(&name, &doc, &read_repo_file));
    }
    let tutorial = &documents().into_iter().find(|(n, _)| n == TUTORIAL).unwrap().1;
    let (blocks, _) = blocks(tutorial);
    for f in TUTORIAL_FILES {
        if !blocks.iter().any(|b| b.marker.as_ref().is_some_and(|(k, p)| k == "file" && p == f)) {
            problems.push(format!("{TUTORIAL}: shows no block marked `<!-- file: {f} -->`"));
        }
    }
    assert!(problems.is_empty(), "the documents have drifted from the files they show:\n{}", problems.join("\n"));
}

#[test]
fn a_changed_character_of_a_fixture_is_caught() {
    let tutorial = &documents().into_iter().find(|(n, _)| n == TUTORIAL).unwrap().1;
    assert!(check_marked(TUTORIAL, tutorial, &read_repo_file).is_empty());
    for f in TUTORIAL_FILES {
        let text = read_repo_file(f).unwrap();
        // Change one character in the middle of the file (a letter or digit
        // to another), and drop the final newline: each is a drift.
        let mid = text.char_indices().filter(|(_, c)| c.is_ascii_alphanumeric()).nth(text.len() / 40).unwrap().0;
        let c = text.as_bytes()[mid];
        let changed = format!("{}{}{}", &text[..mid], if c == b'0' { '1' } else { '0' }, &text[mid + 1..]);
        let truncated = text.trim_end_matches('\n').to_string();
        for edited in [changed, truncated] {
            let read = |p: &str| if p == *f { Some(edited.clone()) } else { read_repo_file(p) };
            let problems = check_marked(TUTORIAL, tutorial, &read);
            assert!(problems.iter().any(|p| p.contains(f)), "an edit of `{f}` went unnoticed");
        }
    }
}

/// `CamelCase` → `camel-case`, as clap names subcommands.
fn kebab(camel: &str) -> String {
    let mut s = String::new();
    for (i, c) in camel.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                s.push('-');
            }
            s.push(c.to_ascii_lowercase());
        } else {
            s.push(c);
        }
    }
    s
}

/// The fields of a struct body (its lines), as long options; `flatten`
/// fields as the type they bring in.
enum Field {
    Long(String),
    Flatten(String),
}

fn fields(body: &[&str]) -> Vec<Field> {
    let mut out = Vec::new();
    let mut attrs = String::new();
    for l in body {
        let t = l.trim();
        if t.starts_with("///") || t.starts_with("//") {
            continue;
        }
        if t.starts_with("#[") {
            attrs.push_str(t);
            continue;
        }
        if let Some((name, ty)) = t.split_once(':') {
            let name = name.trim().trim_start_matches("pub ").trim();
            if !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_') {
                let ty = ty.trim().trim_end_matches(',').trim().to_string();
                if attrs.contains("flatten") {
                    out.push(Field::Flatten(ty));
                } else if let Some(rest) = attrs.split("long").nth(1).filter(|_| attrs.contains("#[arg(")) {
                    // `long = "name"` overrides the field's name.
                    let explicit = rest.trim_start().strip_prefix('=').and_then(|r| r.trim_start().strip_prefix('"')).and_then(|r| r.split('"').next());
                    out.push(Field::Long(explicit.map_or_else(|| name.replace('_', "-"), str::to_string)));
                }
            }
        }
        attrs.clear();
    }
    out
}

/// The lines of the body of `struct NAME {` or of the enum variant
/// `NAME {` starting at `start` (the line with the brace).
fn body<'a>(lines: &[&'a str], start: usize) -> Vec<&'a str> {
    let mut depth = 0i32;
    let mut out = Vec::new();
    for (k, l) in lines[start..].iter().enumerate() {
        if k > 0 {
            out.push(*l);
        }
        depth += l.matches('{').count() as i32 - l.matches('}').count() as i32;
        if depth <= 0 {
            out.pop();
            break;
        }
    }
    out
}

/// `gsim`'s subcommands and the long options of each, from its source.
fn subcommands() -> BTreeMap<String, BTreeSet<String>> {
    let dir = root().join("sim-runtime/cli/src");
    let mut sources = String::new();
    for e in std::fs::read_dir(&dir).expect("cli sources") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "rs") {
            sources.push_str(&std::fs::read_to_string(&p).expect("readable"));
            sources.push('\n');
        }
    }
    let lines: Vec<&str> = sources.lines().collect();
    let structs: BTreeMap<String, Vec<Field>> = lines
        .iter()
        .enumerate()
        .filter_map(|(i, l)| {
            let t = l.trim();
            let rest = t.strip_suffix('{')?.split("struct ").nth(1)?;
            let before = &t[..t.find("struct ")?];
            if !(before.is_empty() || before.starts_with("pub")) {
                return None;
            }
            let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            Some((name, fields(&body(&lines, i))))
        })
        .collect();
    fn expand(fields: &[Field], structs: &BTreeMap<String, Vec<Field>>, out: &mut BTreeSet<String>, depth: usize) {
        for f in fields {
            match f {
                Field::Long(n) => {
                    out.insert(format!("--{n}"));
                }
                Field::Flatten(ty) => {
                    let inner = structs.get(ty).unwrap_or_else(|| panic!("flattened `{ty}` is no struct of the cli sources"));
                    assert!(depth < 8, "flatten too deep at `{ty}`");
                    expand(inner, structs, out, depth + 1);
                }
            }
        }
    }
    let start = lines.iter().position(|l| l.trim() == "enum Command {").expect("`enum Command {` in sim-runtime/cli/src");
    let enum_body = body(&lines, start);
    let mut out = BTreeMap::new();
    let mut k = 0;
    while k < enum_body.len() {
        let l = enum_body[k];
        let indent = l.len() - l.trim_start().len();
        let t = l.trim();
        let name: String = t.chars().take_while(|c| c.is_ascii_alphanumeric()).collect();
        let is_variant = indent == 4 && name.starts_with(|c: char| c.is_ascii_uppercase());
        if is_variant {
            let mut options = BTreeSet::new();
            if t[name.len()..].trim_start().starts_with('{') {
                let b = body(&enum_body, k);
                expand(&fields(&b), &structs, &mut options, 0);
                k += b.len();
            }
            out.insert(kebab(&name), options);
        }
        k += 1;
    }
    assert!(out.len() >= 5 && out.contains_key("check"), "subcommands parsed from the cli sources: {out:?}");
    out
}

/// Words of a shell command, quotes removed; a command line is split into
/// simple commands at `|`, `;`, `&&`, `||` outside quotes.
fn simple_commands(line: &str) -> Vec<Vec<String>> {
    let mut commands = vec![Vec::new()];
    let mut word = String::new();
    let mut in_word = false;
    let mut quote: Option<char> = None;
    let mut chars = line.chars().peekable();
    let end_word = |word: &mut String, in_word: &mut bool, commands: &mut Vec<Vec<String>>| {
        if *in_word {
            commands.last_mut().unwrap().push(std::mem::take(word));
            *in_word = false;
        }
    };
    while let Some(c) = chars.next() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => word.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                in_word = true;
            }
            (None, '|' | ';' | '&') => {
                end_word(&mut word, &mut in_word, &mut commands);
                if chars.peek() == Some(&c) {
                    chars.next();
                }
                commands.push(Vec::new());
            }
            (None, c) if c.is_whitespace() => end_word(&mut word, &mut in_word, &mut commands),
            (None, c) => {
                word.push(c);
                in_word = true;
            }
        }
    }
    end_word(&mut word, &mut in_word, &mut commands);
    commands.retain(|c| !c.is_empty());
    commands
}

/// The problems of one simple command, if it runs `gsim`.
fn check_command(words: &[String], known: &BTreeMap<String, BTreeSet<String>>, at: &str) -> Vec<String> {
    // Skip `VAR=value` assignments and `time`.
    let mut w = words.iter().skip_while(|w| (w.contains('=') && !w.starts_with('-')) || *w == "time");
    let Some(program) = w.next() else { return Vec::new() };
    if program != "gsim" && !program.ends_with("/gsim") {
        return Vec::new();
    }
    let Some(sub) = w.next() else { return Vec::new() }; // `gsim` named in prose
    if sub.starts_with('-') {
        return Vec::new(); // `gsim --help`, `gsim --version`
    }
    let Some(options) = known.get(sub.as_str()) else {
        return vec![format!("{at}: `gsim {sub}` is not a subcommand (they are: {})", known.keys().cloned().collect::<Vec<_>>().join(", "))];
    };
    let mut problems = Vec::new();
    for word in w {
        let Some(opt) = word.strip_prefix("--").map(|o| format!("--{}", o.split('=').next().unwrap())) else { continue };
        if opt != "--help" && opt != "--version" && !options.contains(&opt) {
            problems.push(format!("{at}: `gsim {sub}` has no option `{opt}` (its options: {})", options.iter().cloned().collect::<Vec<_>>().join(" ")));
        }
    }
    problems
}

/// Inline code spans of a line (between single backticks).
fn code_spans(line: &str) -> Vec<&str> {
    line.split('`').skip(1).step_by(2).collect()
}

#[test]
fn every_gsim_command_shown_exists() {
    let known = subcommands();
    for sub in ["check", "assemble", "simulate", "compile", "swing", "optimize", "reproduce", "bench"] {
        assert!(known.contains_key(sub), "`{sub}` not found among the parsed subcommands {known:?}");
    }
    assert!(known["simulate"].contains("--t-end") && known["swing"].contains("--scenario") && known["optimize"].contains("--budget"), "{known:?}");
    let mut problems = Vec::new();
    let mut commands_seen = 0;
    for (name, doc) in documents() {
        let (blocks, _) = blocks(&doc);
        let mut in_block = vec![false; doc.lines().count() + 1];
        for b in &blocks {
            for k in b.line..=b.line + b.lines.len() + 1 {
                if k < in_block.len() {
                    in_block[k] = true;
                }
            }
            let shell = matches!(b.info.as_str(), "sh" | "bash" | "shell");
            let console = b.info == "console";
            // Command lines, with `\` continuations joined.
            let mut pending = String::new();
            for (k, l) in b.lines.iter().enumerate() {
                let command = if console {
                    l.strip_prefix("$ ").map(str::to_string).or_else(|| (!pending.is_empty()).then(|| l.clone()))
                } else if shell && !l.trim_start().starts_with('#') {
                    Some(l.clone())
                } else {
                    None
                };
                let Some(c) = command else {
                    // Output: its inline code is checked like prose.
                    for span in code_spans(l) {
                        for words in simple_commands(span) {
                            problems.extend(check_command(&words, &known, &format!("{name}:{}", b.line + 1 + k)));
                        }
                    }
                    continue;
                };
                let c = c.split(" #").next().unwrap();
                if let Some(cont) = c.strip_suffix('\\') {
                    pending.push_str(cont);
                    pending.push(' ');
                    continue;
                }
                pending.push_str(c);
                for words in simple_commands(&pending) {
                    if words.first().is_some_and(|w| w == "gsim") {
                        commands_seen += 1;
                    }
                    problems.extend(check_command(&words, &known, &format!("{name}:{}", b.line + 1 + k)));
                }
                pending.clear();
            }
        }
        for (k, l) in doc.lines().enumerate() {
            if in_block[k + 1] {
                continue;
            }
            for span in code_spans(l) {
                for words in simple_commands(span) {
                    problems.extend(check_command(&words, &known, &format!("{name}:{}", k + 1)));
                }
            }
        }
    }
    assert!(commands_seen >= 20, "only {commands_seen} `gsim` command lines found in the documents");
    assert!(problems.is_empty(), "the documents show commands gsim does not have:\n{}", problems.join("\n"));
}

#[test]
fn the_command_checker_catches_a_wrong_name() {
    let known = subcommands();
    let check = |line: &str| simple_commands(line).iter().flat_map(|w| check_command(w, &known, "here")).collect::<Vec<_>>();
    assert!(check("gsim simulate m.gmodel --t-end 0.3 --state s.json | head -1").is_empty());
    assert!(check("GSIM_CACHE_DIR=/tmp/c gsim swing --scenario x.json --backend compiled > out.json").is_empty());
    assert_eq!(check("gsim simulte m.gmodel").len(), 1);
    assert_eq!(check("cat x; gsim swing --scenaro x.json").len(), 1);
    assert_eq!(check("gsim optimize --scenario x.json --budget 20 --t-end 1").len(), 1);
    assert!(check("echo 'gsim nothing'").is_empty(), "quoted text is no command");
}
