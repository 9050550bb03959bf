//! The commands on one model file: `eval`, `simulate`, `assemble`,
//! `compile`. Shells over `gsim-load` (the back end) and `sim-runtime`
//! (state files, evaluation, simulation, assembly) that print what they
//! compute.

use crate::{BackendArg, Reported};
use gsim_load::{LoadOptions, LoadedModel};
use serde_json::json;
use sim_runtime::drive::Method;
use sim_runtime::state::State;
use std::path::Path;

fn err(e: impl std::fmt::Display) -> Reported {
    Reported(format!("error: {e}"))
}

/// Opens `file` with `backend`; progress of a compilation on stderr.
fn open(file: &Path, backend: BackendArg) -> Result<LoadedModel, Reported> {
    let options = LoadOptions { backend: backend.choice(), progress: true, ..LoadOptions::default() };
    Ok(gsim_load::open(file, &options)?)
}

/// The state file's state, or the model's initial values.
fn state(model: &LoadedModel, file: Option<&Path>) -> Result<State, Reported> {
    let info = model.system.info();
    match file {
        None => Ok(State::initial(info)),
        Some(p) => State::read(p, info).map_err(err),
    }
}

/// Runs `gsim eval`.
pub(crate) fn eval(file: &Path, state_file: Option<&Path>, variant: Option<&str>, compiled: bool) -> Result<(), Reported> {
    let model = open(file, if compiled { BackendArg::Compiled } else { BackendArg::Interpreted })?;
    let info = model.system.info();
    let v = sim_runtime::eval::variant_index(info, variant).map_err(err)?;
    let s = state(&model, state_file)?;
    let json = sim_runtime::eval::eval_json(&*model.system, v, &s).map_err(err)?;
    outln!("{}", serde_json::to_string_pretty(&json).expect("JSON values serialize"));
    Ok(())
}

/// What `gsim simulate` was asked.
pub(crate) struct SimulateArgs<'a> {
    pub(crate) file: &'a Path,
    pub(crate) state: Option<&'a Path>,
    pub(crate) variant: Option<&'a str>,
    pub(crate) t_end: f64,
    pub(crate) out: Option<&'a Path>,
    pub(crate) json: bool,
    pub(crate) backend: BackendArg,
    pub(crate) method: Method,
}

/// Runs `gsim simulate`.
pub(crate) fn simulate(a: &SimulateArgs<'_>) -> Result<(), Reported> {
    let model = open(a.file, a.backend)?;
    let info = model.system.info();
    // Default: the model's initial variant, as a swing starts.
    let variant = match a.variant {
        Some(_) => sim_runtime::eval::variant_index(info, a.variant).map_err(err)?,
        None => info.initial_variant,
    };
    let s = state(&model, a.state)?;
    let options = sim_runtime::simulate::SimulateOptions { variant, t_end: a.t_end, method: a.method, record: a.out.is_some() };
    let sim = sim_runtime::simulate::simulate(&*model.system, &s.x, &options).map_err(err)?;
    let end = State { x: sim.x_end.clone(), given_inputs: Vec::new() };
    if let Some(dir) = a.out {
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot create {}: {e}", dir.display())))?;
        let inputs = s.x.clone();
        let rows = sim_runtime::record::evaluate(&*model.system, &sim.trajectory, |t, y| {
            let mut x = inputs.clone();
            x[0] = t;
            x[1..1 + y.len()].copy_from_slice(y);
            x
        });
        sim_runtime::record::write_csv(&dir.join("simulation.csv"), info, &rows).map_err(err)?;
    }
    let sim_json = json!({
        "t_end": sim.x_end[0],
        "steps": sim.steps,
        "rhs_evaluations": sim.rhs_evals,
        "variant": info.variants[variant].name,
        "constraint_residual_max": sim.constraint_residual_max,
        "energy_initial": sim.energy_initial,
        "energy_final": sim.energy_final,
        "state": end.to_json(info),
    });
    if let Some(dir) = a.out {
        let path = dir.join("simulation.json");
        sim_runtime::files::write_atomic(&path, (serde_json::to_string_pretty(&sim_json).expect("serializes") + "\n").as_bytes())
            .map_err(|e| err(format!("cannot write {}: {e}", path.display())))?;
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&sim_json).expect("serializes"));
    } else {
        outln!(
            "{}: {} from t = {} s to {} s in variant {} ({})",
            a.file.display(),
            info.name,
            s.x[0],
            sim.x_end[0],
            info.variants[variant].name,
            model.backend.name()
        );
        outln!("  {} steps, {} rhs evaluations", sim.steps, sim.rhs_evals);
        outln!("  energy {:.9e} J -> {:.9e} J (change {:.3e} J)", sim.energy_initial, sim.energy_final, sim.energy_final - sim.energy_initial);
        if !info.constraints.is_empty() {
            outln!("  largest configuration-constraint residual {:.3e}", sim.constraint_residual_max);
        }
        if let Some(d) = a.out {
            outln!("  wrote {}/simulation.csv and simulation.json", d.display());
        }
    }
    Ok(())
}

/// Runs `gsim assemble`.
pub(crate) fn assemble(file: &Path, state_file: Option<&Path>, hold: &[String], variant: Option<&str>) -> Result<(), Reported> {
    let model = open(file, BackendArg::Interpreted)?;
    let info = model.system.info();
    let variant = match variant {
        Some(_) => sim_runtime::eval::variant_index(info, variant).map_err(err)?,
        None => info.initial_variant,
    };
    let s = state(&model, state_file)?;
    if info.constraints.is_empty() {
        errln!("note: {} has no constraints; the state is unchanged", file.display());
    }
    let a = sim_runtime::constraints::assemble(&*model.system, &s.x, hold, variant).map_err(err)?;
    errln!(
        "assembled in {} Newton steps (variant {}): largest residual {:.1e} (position), {:.1e} (velocity)",
        a.iterations, info.variants[variant].name, a.residuals.position, a.residuals.velocity
    );
    let out = State { x: a.x, given_inputs: Vec::new() };
    outln!("{}", serde_json::to_string_pretty(&out.to_json(info)).expect("serializes"));
    Ok(())
}

/// Runs `gsim compile`: builds the model's compiled code into the cache (or
/// finds it there).
pub(crate) fn compile(file: &Path) -> Result<(), Reported> {
    let options = LoadOptions { progress: true, ..LoadOptions::default() };
    let entry = gsim_load::compile_cached(file, &options)?;
    if entry.built_now {
        outln!("compiled {} in {:.1} s: {}", file.display(), entry.build_seconds, entry.library.display());
    } else {
        outln!("{} is already compiled: {} (built in {:.1} s)", file.display(), entry.library.display(), entry.build_seconds);
    }
    outln!("every command now runs it compiled (--backend auto); an edit to the file makes it interpreted again until recompiled");
    Ok(())
}
