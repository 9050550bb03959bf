//! `gsim eval`: one evaluation of the equations, printed as EVAL JSON, by the
//! interpreter or by compiled code (bundled, or built into the cache), for
//! any model file.

use crate::Reported;
use gsim_system::{Scratch, System};
use serde_json::{Map, Value, json};

/// Runs `gsim eval`.
pub(crate) fn run(
    file: &std::path::Path,
    state: Option<&std::path::Path>,
    variant: Option<&str>,
    compiled: bool,
) -> Result<(), Reported> {
    let choice = if compiled { gsim_load::BackendChoice::Compiled } else { gsim_load::BackendChoice::Interpreted };
    let loaded = gsim_load::open(file, &gsim_load::LoadOptions { backend: choice, ..Default::default() })?;
    let model = &loaded.compiled.as_ref().expect("opened from a file").model;
    let system: &dyn System = &*loaded.system;
    let info = system.info();
    let v = match variant {
        None => 0,
        Some(name) => info.variant(name).ok_or_else(|| {
            let names: Vec<&str> = info.variants.iter().map(|v| v.name.as_str()).collect();
            let hint = model_dsl::diag::suggest(name, names.iter().copied())
                .map_or(String::new(), |s| format!("; did you mean `{s}`?"));
            Reported(format!("error: unknown variant `{name}` (the model has {}){hint}", names.join(", ")))
        })?,
    };
    let inputs = match state {
        None => crate::state::initial(info),
        Some(p) => crate::state::read(p, model, info)?,
    };
    // A held input is an unknown of this variant.
    for &l in &info.variants[v].locks {
        let name = &info.inputs[info.locks[l].held_by];
        if inputs.given_inputs.iter().any(|g| g == name) {
            return Err(Reported(format!(
                "error: `{name}` holds a lock in variant `{}`, so it is an unknown there; remove it from `inputs`",
                info.variants[v].name
            )));
        }
    }
    let mut out = vec![0.0; info.full_len(v)];
    system.full(v, &inputs.x, &mut Scratch::for_system(system), &mut out);
    let json = to_json(info, v, &out)?;
    println!("{}", serde_json::to_string_pretty(&json).expect("JSON values serialize"));
    Ok(())
}

/// EVAL JSON from a full evaluation `[q̇, u̇, holding, reactions, outputs]`.
fn to_json(info: &gsim_system::ModelInfo, v: usize, out: &[f64]) -> Result<Value, Reported> {
    let (nq, nu) = (info.coordinates.len(), info.speeds.len());
    let held: Vec<&str> = info.variants[v].locks.iter().map(|&l| info.inputs[info.locks[l].held_by].as_str()).collect();
    let (nh, nr) = (held.len(), info.reactions.len());
    let mut bad: Vec<String> = Vec::new();
    let mut section = |names: &mut dyn Iterator<Item = &str>, values: &[f64]| -> Map<String, Value> {
        let mut m = Map::new();
        for (n, x) in names.zip(values) {
            if !x.is_finite() {
                bad.push(n.to_string());
            }
            m.insert(n.to_string(), json!(x));
        }
        m
    };
    let udot = section(&mut info.speeds.iter().map(String::as_str), &out[nq..nq + nu]);
    let qdot = section(&mut info.coordinates.iter().map(String::as_str), &out[..nq]);
    let holding = section(&mut held.iter().copied(), &out[nq + nu..nq + nu + nh]);
    let outputs = section(&mut info.outputs.iter().map(String::as_str), &out[nq + nu + nh + nr..]);
    if !bad.is_empty() {
        return Err(Reported(format!(
            "error: the equations of variant `{}` are singular or undefined at this state: {} not finite (is the mass matrix singular, or an output out of its domain?)",
            info.variants[v].name,
            bad.join(", ")
        )));
    }
    Ok(json!({
        "variant": info.variants[v].name,
        "udot": udot,
        "qdot": qdot,
        "holding": holding,
        "outputs": outputs,
    }))
}
