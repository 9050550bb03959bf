//! Hostile input and interrupted or repeated runs, end to end: each test is
//! one class of what a probe of the binary found (a panic, a hang, a silent
//! wrong result, lost results) and checks that it is now a clear error, with
//! nothing already written lost.

use crate::common::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The shipped controls of the default golfer, as a controls file.
fn shipped_controls() -> serde_json::Value {
    let dir = scratch_dir("shipped");
    let (code, _, err) = gsim(&["swing", "--out", &dir.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    json(&std::fs::read_to_string(dir.join("controls.json")).unwrap())["controls"].clone()
}

/// The bundled reference scenario with its model path made absolute.
fn reference_scenario() -> serde_json::Value {
    let mut s = json(&std::fs::read_to_string(models().join("golfer6.swing.json")).unwrap());
    s["model"] = model("golfer6.gmodel").into();
    s
}

#[test]
fn usage_errors_exit_1_help_exits_0() {
    let (code, _, err) = gsim(&["swing", "--no-such-option"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("unexpected argument '--no-such-option'"), "{err}");
    let (code, out, _) = gsim(&["--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("Usage: gsim"), "{out}");
}

#[test]
fn a_full_disk_on_stdout_is_an_error_and_a_closed_stderr_no_panic() {
    let full = || std::fs::OpenOptions::new().write(true).open("/dev/full").expect("/dev/full");
    let out = Command::new(env!("CARGO_BIN_EXE_gsim")).args(["swing", "--json"]).stdout(full()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("error: cannot write to standard output: No space left on device"), "{err}");
    // Errors that cannot be printed still end with status 1, not a panic (101).
    let bad = scratch("bad-stderr.gmodel", "newtonian N\nframes A\nsimprot(N, B, 1, 1)\n");
    let out = Command::new(env!("CARGO_BIN_EXE_gsim")).args(["check", &bad]).stderr(full()).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn a_repeated_json_key_is_refused_not_silently_overridden() {
    let text = serde_json::to_string_pretty(&reference_scenario()).unwrap().replacen("\"t_max\": 0.4", "\"t_max\": 0.4,\n  \"t_max\": 5", 1);
    let sc = scratch("dup-key.swing.json", &text);
    let (code, _, err) = gsim(&["swing", "--scenario", &sc]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("duplicate key `t_max` at line"), "{err}");
    let controls = scratch("dup-key.controls.json", "{\"TORSO.onset\": 0, \"TORSO.onset\": 0.1}");
    let (code, _, err) = gsim(&["swing", "--controls", &controls]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("duplicate key `TORSO.onset`"), "{err}");
}

#[test]
fn controls_outside_their_bounds_are_refused_not_clamped() {
    let mut c = shipped_controls();
    c["WRIST.onset"] = 1e300.into();
    let f = scratch("huge-onset.json", &c.to_string());
    let (code, _, err) = gsim(&["swing", "--controls", &f]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("control `WRIST.onset` = 1e300 s is outside its bounds [0, 0.3] s"), "{err}");
    c["WRIST.onset"] = 0.45.into();
    let f = scratch("outside-start.json", &c.to_string());
    let (code, _, err) = gsim(&["optimize", "--start", &f, "--budget", "50"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("control `WRIST.onset` = 0.45 s is outside its bounds [0, 0.3] s"), "{err}");
    c["WRIST.onset"] = (-0.1).into();
    let f = scratch("negative-onset.json", &c.to_string());
    let (code, _, err) = gsim(&["swing", "--controls", &f]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("control `WRIST.onset` must be a finite time ≥ 0 s, not -0.1"), "{err}");
}

#[test]
fn a_budget_without_a_generation_says_so() {
    let (code, _, err) = gsim(&["optimize", "--budget", "0"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("a budget of 0 simulations runs no search"), "{err}");
    let (code, _, err) = gsim(&["optimize", "--budget", "3"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("does not cover one generation"), "{err}");
    assert!(!err.contains("every simulation of the search failed"), "{err}");
}

#[test]
fn an_earlier_run_is_continued_or_replaced_only_when_asked() {
    let dir = scratch_dir("earlier-run");
    let d = dir.display().to_string();
    let (code, _, err) = gsim(&["optimize", "--budget", "100", "--out", &d]);
    assert_eq!(code, 0, "{err}");
    let before = std::fs::read(dir.join("checkpoint.json")).unwrap();
    let (code, _, err) = gsim(&["optimize", "--budget", "100", "--seed", "2", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("holds an earlier run (checkpoint.json, controls.json"), "{err}");
    assert!(err.contains("--resume") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(dir.join("checkpoint.json")).unwrap(), before, "the refused run touched the checkpoint");
    let (code, _, err) = gsim(&["optimize", "--budget", "100", "--seed", "2", "--out", &d, "--force"]);
    assert_eq!(code, 0, "{err}");
    assert_ne!(std::fs::read(dir.join("checkpoint.json")).unwrap(), before);
    // An output that cannot be written is found before the search, not after.
    let blocked = scratch_dir("blocked-out");
    std::fs::create_dir_all(blocked.join("history.csv")).unwrap();
    let t0 = Instant::now();
    let (code, _, err) = gsim(&["optimize", "--budget", "20000", "--force", "--out", &blocked.display().to_string()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("history.csv is a folder"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20), "it searched first");
}

#[test]
fn a_resume_must_be_the_same_run_and_a_sound_checkpoint() {
    let dir = scratch_dir("identity");
    let d = dir.display().to_string();
    let (code, _, err) = gsim(&["optimize", "--budget", "100", "--seed", "4", "--out", &d]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = gsim(&["optimize", "--budget", "200", "--golfer", "fast", "--resume", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("written by another run: golfer: the checkpoint has \"medium\", this run \"fast\""), "{err}");
    let (code, _, err) = gsim(&["optimize", "--budget", "200", "--seed", "5", "--resume", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("seed: the checkpoint has 4, this run 5"), "{err}");
    let (code, _, err) = gsim(&["optimize", "--budget", "200", "--method", "ga", "--resume", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("was the run started with another --method?"), "{err}");
    // Without --seed a resume takes the checkpoint's.
    let (code, out, err) = gsim(&["optimize", "--budget", "200", "--resume", "--json", "--out", &d]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(json(&out)["seed"], 4);
    // A tampered checkpoint: located, and no hint about --method.
    let path = dir.join("checkpoint.json");
    let mut cp = json(&std::fs::read_to_string(&path).unwrap());
    cp["optimizer"]["config"]["bounds"]["lower"][0] = "5".into();
    std::fs::write(&path, cp.to_string()).unwrap();
    let (code, _, err) = gsim(&["optimize", "--budget", "300", "--resume", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("optimizer.config.bounds"), "{err}");
    assert!(!err.contains("--method"), "{err}");
    // Nothing to resume.
    let empty = scratch_dir("nothing-to-resume");
    let (code, _, err) = gsim(&["optimize", "--resume", "--out", &empty.display().to_string()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("nothing to resume") && !err.contains("--method"), "{err}");
}

/// Waits until `path` exists, at most `limit`.
fn wait_for(path: &Path, limit: Duration) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(t0.elapsed() < limit, "{} did not appear", path.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn sigint_checkpoints_a_locked_run_and_says_how_to_resume_it() {
    let dir = scratch_dir("sigint");
    let d = dir.display().to_string();
    let child = Command::new(env!("CARGO_BIN_EXE_gsim"))
        .args(["optimize", "--budget", "20000", "--seed", "9", "--out", &d])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&dir.join("checkpoint.json"), Duration::from_secs(60));
    // A second run on the same folder while the first holds it.
    let (code, _, err) = gsim(&["optimize", "--budget", "100", "--resume", "--out", &d]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&format!("another gsim run (process {}) is writing into", child.id())), "{err}");
    let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted after generation"), "{err}");
    let resume = err.lines().find_map(|l| l.strip_prefix("continue with: ")).unwrap_or_else(|| panic!("no resume command: {err}"));
    assert!(resume.ends_with("--resume") && resume.contains("--seed 9"), "{resume}");
    // The checkpoint is whole: the printed command continues the run.
    // (with a smaller budget, to end soon)
    let mut args: Vec<&str> = resume.split(' ').skip(1).collect();
    let b = args.iter().position(|a| *a == "--budget").unwrap();
    args[b + 1] = "300";
    let (code, _, err) = gsim(&args);
    assert_eq!(code, 0, "{err}");
}

#[cfg(unix)]
#[test]
fn a_fifo_or_a_device_is_refused_without_blocking() {
    let dir = scratch_dir("fifo");
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("pipe.json");
    if !Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()) {
        return; // no mkfifo here
    }
    let f = fifo.display().to_string();
    for args in [vec!["swing", "--scenario", &f], vec!["swing", "--controls", &f], vec!["swing", "--controls", "/dev/zero"]] {
        let t0 = Instant::now();
        let (code, _, err) = gsim(&args);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(err.contains("not a regular file") || err.contains("a FIFO") || err.contains("a device"), "{args:?}: {err}");
        assert!(t0.elapsed() < Duration::from_secs(30), "{args:?} blocked");
    }
}

#[test]
fn a_path_or_a_name_reaches_generated_code_only_escaped() {
    let dir = scratch_dir("newline-path");
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("evil\npub fn injected() {}\n.gmodel");
    std::fs::write(
        &model,
        "newtonian N\nbodies ROD\npoints PIN\nconstants L = 1 m, M = 1 kg, G = 9.81 m/s^2\ncoordinates Q\nspeeds U\n\
         mass ROD = M\ninertia ROD, 0 kg*m^2, M*L^2/12, M*L^2/12\nsimprot(N, ROD, 3, Q)\nQ' = U\nP_PIN_RODO> = L/2*ROD1>\n\
         gravity(-G*N2>)\nspecified T : N*m\ntorque(N/ROD, T*N3>)\nlock STILL: U = 0 held by T\nvariant ALL = {}\nvariant HELD = {STILL}\n",
    )
    .unwrap();
    let (code, out, err) = gsim(&["codegen", &model.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    let first = out.lines().next().unwrap();
    assert!(first.starts_with("// @generated by `gsim codegen ") && first.contains("evil\\npub fn injected() {}\\n.gmodel"), "{first}");
    assert!(!out.lines().any(|l| l.trim_start().starts_with("pub fn injected")), "the path injected code");
    // The variant named ALL gets another identifier; `Variant::ALL` stays the list.
    assert!(out.contains("ALL_2"), "{out}");
    assert!(out.contains("pub const ALL: [Variant; 2usize] = [Variant::ALL_2, Variant::HELD]"), "{out}");
}
