//! ARCHITECTURE.md, checked: every file and folder it names exists (within
//! the crate whose section names it), the crates depend on each other only as
//! its invariants say, the generic runtime names no golf quantity, and the
//! binary builds no simulation or search of its own. A doc that drifts from
//! the tree fails here (rust-analyzer's `tidy.rs` does the same for its own).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Every backticked token of `text`.
fn backticked(text: &str) -> Vec<&str> {
    text.split('`').skip(1).step_by(2).collect()
}

/// Files under `dir`, recursively.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                if !p.ends_with("target") {
                    stack.push(p);
                }
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn every_path_architecture_md_names_exists() {
    let doc = read("ARCHITECTURE.md");
    let mut missing = Vec::new();
    // Sections `### \`dir/\` — ...`: their files are looked up under `dir`.
    let mut section: Option<PathBuf> = None;
    for line in doc.lines() {
        if let Some(rest) = line.strip_prefix("### `") {
            let dir = rest.split('`').next().unwrap();
            let p = root().join(dir);
            if !p.is_dir() {
                missing.push(format!("section folder {dir}"));
            }
            section = Some(p);
            continue;
        }
        for token in backticked(line) {
            // (Bare `.md` names are the reports commands write, not files here.)
            let is_file = [".rs", ".pest", ".gmodel", ".json", ".toml"].iter().any(|e| token.ends_with(e)) || token.ends_with(".md") && token.contains('/');
            let is_dir = token.ends_with('/') && !token.contains(' ');
            if !(is_file || is_dir) || token.contains(' ') || token.contains('*') {
                continue;
            }
            // Tokens written from the repository root, or within the section's crate.
            let candidates = [Some(root()), section.clone()];
            let found = candidates.iter().flatten().any(|base| {
                let direct = base.join(token);
                let name = token.trim_end_matches('/');
                direct.exists()
                    || (is_file && files(base).iter().any(|f| f.ends_with(token)))
                    || (is_dir && files(base).iter().any(|f| f.parent().is_some_and(|p| p.ends_with(name))))
            });
            if !found {
                missing.push(token.to_string());
            }
        }
    }
    assert!(missing.is_empty(), "ARCHITECTURE.md names what the tree lacks: {missing:?}");
}

/// The workspace crates `manifest`'s `[dependencies]` names.
fn workspace_dependencies(manifest: &str) -> Vec<String> {
    const CRATES: [&str; 9] = ["model-dsl", "codegen", "gsim-system", "sim-runtime", "gsim-load", "gsim-golf", "models", "gmodel-macro", "gsim"];
    let text = read(manifest);
    let deps = text.split("[dependencies]").nth(1).unwrap_or("").split("\n[").next().unwrap_or("");
    deps.lines()
        .filter_map(|l| l.split(['.', '=', ' ']).next())
        .filter(|name| CRATES.contains(name))
        .map(str::to_string)
        .collect()
}

#[test]
fn crates_depend_on_each_other_as_the_invariants_say() {
    let rules: [(&str, &[&str]); 6] = [
        // Depends on nothing.
        ("sim-runtime/system/Cargo.toml", &[]),
        ("model-dsl/Cargo.toml", &["gsim-system"]),
        ("codegen/Cargo.toml", &["model-dsl", "gsim-system"]),
        // Never sees a symbolic expression or model text.
        ("sim-runtime/Cargo.toml", &["gsim-system"]),
        ("sim-runtime/load/Cargo.toml", &["model-dsl", "codegen", "models", "gsim-system"]),
        // Opens models through gsim-load only.
        ("sim-runtime/golf/Cargo.toml", &["sim-runtime", "gsim-system", "gsim-load", "models"]),
    ];
    for (manifest, allowed) in rules {
        for d in workspace_dependencies(manifest) {
            assert!(allowed.contains(&d.as_str()), "{manifest} depends on `{d}`; ARCHITECTURE.md allows {allowed:?}");
        }
    }
}

/// Code lines (comments dropped) of every `.rs` file under `dir`.
fn code_lines(dir: &str) -> Vec<(PathBuf, usize, String)> {
    let mut out = Vec::new();
    for f in files(&root().join(dir)).into_iter().filter(|f| f.extension().is_some_and(|e| e == "rs")) {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if !code.trim().is_empty() {
                out.push((f.clone(), i + 1, code.to_string()));
            }
        }
    }
    out
}

#[test]
fn the_generic_runtime_names_no_golf_quantity() {
    // Every name of the reference model that is not a plain letter: its
    // coordinates, speeds, inputs, outputs, locks, actuators, variants.
    let m = gsim_tests::model("golfer6.gmodel");
    let mut names: Vec<String> = Vec::new();
    names.extend(m.coordinates.iter().map(|c| c.name.clone()));
    names.extend(m.speeds.iter().map(|c| c.name.clone()));
    names.extend(m.inputs.iter().map(|c| c.name.clone()));
    names.extend(m.outputs.iter().map(|c| c.name.clone()));
    names.extend(m.locks.iter().map(|c| c.name.clone()));
    names.extend(m.actuators.iter().map(|c| c.name.clone()));
    names.extend(m.variants.iter().map(|c| c.name.clone()));
    names.retain(|n| n.len() > 2);
    let mut found = Vec::new();
    for (file, line, code) in code_lines("sim-runtime/src") {
        for literal in code.split('"').skip(1).step_by(2) {
            for n in &names {
                let whole = literal.split(|c: char| !c.is_ascii_alphanumeric() && c != '_').any(|w| w == n);
                if whole {
                    found.push(format!("{}:{line}: \"{literal}\"", file.display()));
                }
            }
        }
        for word in ["golfer", "club", "Golfer", "Club"] {
            if code.contains(word) {
                found.push(format!("{}:{line}: {}", file.display(), code.trim()));
            }
        }
    }
    assert!(found.is_empty(), "sim-runtime names golf quantities (they belong to gsim-golf or a scenario): {found:#?}");
}

#[test]
fn the_binary_builds_no_simulation_or_search_of_its_own() {
    // What the libraries own: integrators, optimisers and their runner, the
    // driven run, the objective, the metrics.
    let owned = ["integrate::", "Cmaes::new", "GeneticAlgorithm::new", "Runner::new", "Drive::new", "Objective::new", "measure(", "ConstraintSet::new"];
    let mut found = Vec::new();
    for (file, line, code) in code_lines("sim-runtime/cli/src") {
        for o in owned {
            if code.contains(o) {
                found.push(format!("{}:{line}: {}", file.display(), code.trim()));
            }
        }
    }
    assert!(found.is_empty(), "the CLI does library work: {found:#?}");
}
