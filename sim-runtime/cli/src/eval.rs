//! `gsim eval`: one evaluation of the equations, printed as EVAL JSON.

use crate::Reported;
use codegen::Interpreter;
use serde_json::{Map, Value, json};

/// Runs `gsim eval`.
pub(crate) fn run(file: &std::path::Path, state: Option<&std::path::Path>, variant: Option<&str>) -> Result<(), Reported> {
    let c = crate::compile(file)?;
    let model = &c.model;
    let interp = Interpreter::new(model).map_err(|e| Reported(format!("error: {}: {e}", file.display())))?;
    let v = match variant {
        None => 0,
        Some(name) => interp.variant_names.iter().position(|n| n == name).ok_or_else(|| {
            let hint = model_dsl::diag::suggest(name, interp.variant_names.iter().map(String::as_str))
                .map_or(String::new(), |s| format!("; did you mean `{s}`?"));
            Reported(format!("error: unknown variant `{name}` (the model has {}){hint}", interp.variant_names.join(", ")))
        })?,
    };
    let l = &interp.layout;
    let inputs = match state {
        None => crate::state::initial(model, l),
        Some(p) => crate::state::read(p, model, l)?,
    };
    // A held input is an unknown of this variant.
    for &h in &interp.held[v] {
        let name = &l.inputs[h as usize].0;
        if inputs.given_inputs.iter().any(|g| g == name) {
            return Err(Reported(format!(
                "error: `{name}` holds a lock in variant `{}`, so it is an unknown there; remove it from `inputs`",
                interp.variant_names[v]
            )));
        }
    }
    let mut scratch = Vec::new();
    let mut out = vec![0.0; interp.full_len(v)];
    interp.eval_full(v, &inputs.x, &mut scratch, &mut out);
    let json = to_json(&interp, v, &out)?;
    println!("{}", serde_json::to_string_pretty(&json).expect("JSON values serialize"));
    Ok(())
}

/// EVAL JSON from the full tape's outputs `[q̇, u̇, holding, reactions, outputs]`.
fn to_json(interp: &Interpreter, v: usize, out: &[f64]) -> Result<Value, Reported> {
    let l = &interp.layout;
    let (nq, nu, nh, nr) = (l.coordinates.len(), l.speeds.len(), interp.held[v].len(), l.reactions.len());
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
    let udot = section(&mut l.speeds.iter().map(String::as_str), &out[nq..nq + nu]);
    let qdot = section(&mut l.coordinates.iter().map(String::as_str), &out[..nq]);
    let holding = section(&mut interp.held[v].iter().map(|&h| l.inputs[h as usize].0.as_str()), &out[nq + nu..nq + nu + nh]);
    let outputs = section(&mut l.outputs.iter().map(String::as_str), &out[nq + nu + nh + nr..]);
    if !bad.is_empty() {
        return Err(Reported(format!(
            "error: the equations of variant `{}` are singular or undefined at this state: {} not finite (is the mass matrix singular, or an output out of its domain?)",
            interp.variant_names[v],
            bad.join(", ")
        )));
    }
    Ok(json!({
        "variant": interp.variant_names[v],
        "udot": udot,
        "qdot": qdot,
        "holding": holding,
        "outputs": outputs,
    }))
}
