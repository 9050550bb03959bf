//! A recorded run, evaluated: at every accepted step the inputs as applied
//! (muscle torques, or holding torques where a lock holds), the reactions,
//! every output and the state derivative; and the time series as CSV (one
//! column per state, input, reaction and output, units in the header).

use crate::drive::{Drive, DriveResult, Sample};
use crate::muscle::Window;
use gsim_system::{ModelInfo, Scratch, System};
use std::path::Path;

/// One recorded step with everything evaluated: inputs applied, full outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time.
    pub t: f64,
    /// Variant in force.
    pub variant: usize,
    /// `[q, u]`.
    pub y: Vec<f64>,
    /// Inputs as applied: muscle torques, or holding torques where held.
    pub inputs: Vec<f64>,
    /// Every output.
    pub outputs: Vec<f64>,
    /// Reactions.
    pub reactions: Vec<f64>,
    /// `[q̇, u̇]`.
    pub ydot: Vec<f64>,
}

/// Evaluates every recorded step of a driven run (and its stop state).
pub fn rows(drive: &Drive<'_>, windows: &[Window], result: &DriveResult) -> Vec<Row> {
    let mut samples: Vec<Sample> = result.trajectory.clone();
    if let Some(stop) = &result.stop {
        if samples.last().is_none_or(|s| s.t < stop.t) {
            samples.push(Sample { t: stop.t, y: stop.y.clone(), variant: stop.variant });
        }
    }
    let mut inputs = drive.inputs(windows);
    evaluate(drive.system(), &samples, |t, y| inputs.at(t, y))
}

/// Evaluates recorded steps: `inputs_at(t, y)` gives the input vector
/// `[t, q, u, constants, inputs]` there (the muscles applied, or constant
/// inputs); held inputs take their holding torques.
pub fn evaluate(sys: &dyn System, samples: &[Sample], mut inputs_at: impl FnMut(f64, &[f64]) -> Vec<f64>) -> Vec<Row> {
    let info = sys.info();
    let mut scratch = Scratch::for_system(sys);
    let n = info.coordinates.len() + info.speeds.len();
    samples
        .iter()
        .map(|s| {
            let (t, variant, y) = (s.t, s.variant, &s.y);
            let mut x = inputs_at(t, y);
            let mut out = vec![0.0; info.full_len(variant)];
            sys.full(variant, &x, &mut scratch, &mut out);
            let locks = &info.variants[variant].locks;
            for (k, &l) in locks.iter().enumerate() {
                x[info.inputs_offset() + info.locks[l].held_by] = out[n + k];
            }
            let r0 = n + locks.len();
            let o0 = r0 + info.reactions.len();
            Row {
                t,
                variant,
                y: y.clone(),
                inputs: x[info.inputs_offset()..].to_vec(),
                outputs: out[o0..].to_vec(),
                reactions: out[r0..o0].to_vec(),
                ydot: out[..n].to_vec(),
            }
        })
        .collect()
}

/// A time series that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    /// The file.
    pub path: String,
    /// Why.
    pub message: String,
}

fn io(path: &Path, e: impl std::fmt::Display) -> WriteError {
    WriteError { path: path.display().to_string(), message: e.to_string() }
}

/// Writes the time series: `t`, `variant`, coordinates, speeds, inputs as
/// applied (muscle or holding torques), reactions, outputs.
pub fn write_csv(path: &Path, info: &ModelInfo, rows: &[Row]) -> Result<(), WriteError> {
    // Written whole into a temporary file, then renamed over the old one.
    crate::files::replace_with(path, |tmp| write_csv_to(tmp, info, rows).map_err(|e| std::io::Error::other(e.message))).map_err(|e| io(path, e))
}

fn write_csv_to(path: &Path, info: &ModelInfo, rows: &[Row]) -> Result<(), WriteError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| io(path, e))?;
    let u = &info.units;
    let mut header = vec!["t [s]".to_string(), "variant".to_string()];
    let named = |names: &[String], units: &[String]| -> Vec<String> {
        names.iter().zip(units).map(|(n, u)| format!("{n} [{u}]")).collect()
    };
    header.extend(named(&info.coordinates, &u.coordinates));
    header.extend(named(&info.speeds, &u.speeds));
    header.extend(named(&info.inputs, &u.inputs));
    header.extend(named(&info.reactions, &u.reactions));
    header.extend(named(&info.outputs, &u.outputs));
    w.write_record(&header).map_err(|e| io(path, e))?;
    for r in rows {
        let mut rec = vec![format!("{}", r.t), info.variants[r.variant].name.clone()];
        rec.extend(r.y.iter().chain(&r.inputs).chain(&r.reactions).chain(&r.outputs).map(|v| format!("{v}")));
        w.write_record(&rec).map_err(|e| io(path, e))?;
    }
    w.flush().map_err(|e| io(path, e))
}

