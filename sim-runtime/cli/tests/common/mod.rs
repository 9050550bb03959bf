//! Helpers of the `gsim` end-to-end tests: run the binary, find the bundled
//! models and fixtures, make scratch folders, read JSON and CSV.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `gsim` with `args`: exit status, stdout, stderr.
pub(crate) fn gsim(args: &[&str]) -> (i32, String, String) {
    gsim_in(None, &[], args)
}

/// Runs `gsim` in folder `dir` (if any) with extra environment variables.
pub(crate) fn gsim_in(dir: Option<&Path>, env: &[(&str, &Path)], args: &[&str]) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gsim"));
    c.args(args);
    if let Some(d) = dir {
        c.current_dir(d);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().expect("gsim runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

/// The bundled models' folder.
pub(crate) fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// A bundled model's path.
pub(crate) fn model(name: &str) -> String {
    models().join(name).display().to_string()
}

/// The test fixtures' folder (`tests/fixtures`).
pub(crate) fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures")
}

/// A file with `text` in this test process's scratch folder.
pub(crate) fn scratch(name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("gsim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// A fresh, empty scratch folder (not yet created).
pub(crate) fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gsim-cli-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Parses JSON or fails with the text.
pub(crate) fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

/// A CSV time series: its column names (units stripped) and rows.
pub(crate) struct Series {
    /// Column names without the ` [unit]` suffix.
    pub(crate) names: Vec<String>,
    /// Rows of numbers (the `variant` column is NaN).
    pub(crate) rows: Vec<Vec<f64>>,
}

impl Series {
    /// Reads a CSV file written by `gsim`.
    pub(crate) fn read(path: &Path) -> Series {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let names = lines.next().expect("a header").split(',').map(|h| h.split(" [").next().unwrap().to_string()).collect();
        let rows = lines.map(|l| l.split(',').map(|c| c.parse().unwrap_or(f64::NAN)).collect()).collect();
        Series { names, rows }
    }

    /// Index of column `name`.
    pub(crate) fn col(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no column `{name}` in {:?}", self.names))
    }
}
