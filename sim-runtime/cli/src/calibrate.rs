//! `gsim calibrate`: chooses each golfer's strength constant so that the
//! optimised clubhead speed with the calibration club hits the thesis's
//! target (Table 3.1.2.1), and prints the parameter lines to ship.
//!
//! Speed grows like a power of the strength; each step fits that power
//! through the last two optimisations (log–log secant) and aims at the
//! target. Every optimisation is `gsim optimize` with a fixed seed, so the
//! calibration is deterministic. `--from-shipped` starts each at the shipped
//! controls, the way `scripts/ship-swings.sh` refines them, so that a
//! calibration and the shipped swings agree.

use crate::Reported;
use crate::optimize::{SearchMethod, search};
use crate::swing::{Pick, controls, setup};
use serde_json::{Map, Value, json};

/// Most optimisations per golfer.
const MAX_STEPS: usize = 8;

/// Runs `gsim calibrate`.
pub(crate) fn run(scenario: Option<&std::path::Path>, method: SearchMethod, seed: u64, budget: Option<u64>, from_shipped: bool, json: bool) -> Result<(), Reported> {
    if from_shipped && method != SearchMethod::Cmaes {
        return Err(Reported("error: --from-shipped works with --method cmaes".into()));
    }
    let base = setup(Pick { scenario, ..Pick::default() })?;
    let cal = base.scenario.calibration.clone().ok_or_else(|| Reported("error: the scenario has no `calibration`".into()))?;
    let mut results = Map::new();
    let mut lines = Vec::new();
    for (golfer, &target) in &cal.targets {
        let mut s = setup(Pick { scenario, golfer: Some(golfer), club: Some(&cal.club) })?;
        let info = s.system.info();
        let k = info.constant(&cal.constant).ok_or_else(|| Reported(format!("error: calibration: model `{}` has no constant `{}`", info.name, cal.constant)))?;
        let set = s.scenario.golfers.get(golfer).cloned().unwrap_or_default();
        let start = if from_shipped { Some(controls(&s, None)?) } else { None };
        let mut x = s.constants[k];
        let mut history: Vec<(f64, f64)> = Vec::new();
        // v ∝ x^power near the answer; speed grows about like √strength.
        let mut power = 0.5;
        loop {
            // The value shipped is the one measured.
            x = round_sig(x);
            s.constants[k] = x;
            let v = search(&s, method, seed, budget, None, false, start.as_deref(), false)?.speed;
            eprintln!("{golfer}: {} = {x:.5} gives {v:.3} m/s (target {target})", cal.constant);
            history.push((x, v));
            if (v - target).abs() <= cal.tolerance / 2.0 || history.len() == MAX_STEPS {
                break;
            }
            // The optimum is found afresh at every strength, so speed is a
            // slightly noisy function of it: interpolate between the closest
            // points either side of the target once there are some, else
            // fit the power through the last two.
            let below = history.iter().filter(|p| p.1 < target).max_by(|a, b| a.1.total_cmp(&b.1));
            let above = history.iter().filter(|p| p.1 > target).min_by(|a, b| a.1.total_cmp(&b.1));
            let pair = match (below, above) {
                (Some(&b), Some(&a)) => Some((b, a)),
                _ => history.len().checked_sub(2).map(|i| (history[i], history[i + 1])),
            };
            if let Some(((x0, v0), (x1, v1))) = pair {
                let p = (v1 / v0).ln() / (x1 / x0).ln();
                if p.is_finite() && p > 0.0 {
                    power = p.clamp(0.2, 1.5);
                }
            }
            let (x0, v0) = match (below, above) {
                (Some(&b), Some(_)) => b,
                _ => (x, v),
            };
            x = x0 * (target / v0).powf(1.0 / power);
        }
        let &(x, v) = history.iter().min_by(|a, b| (a.1 - target).abs().total_cmp(&(b.1 - target).abs())).expect("at least one step");
        if (v - target).abs() > cal.tolerance {
            return Err(Reported(format!("error: calibration of `{golfer}` did not converge: best {x} gives {v:.3} m/s, target {target} ± {}", cal.tolerance)));
        }
        lines.push(format!("parameters {set}: {} = {x}", cal.constant));
        results.insert(golfer.clone(), json!({ "constant": cal.constant, "value": x, "clubhead_speed": v, "target": target, "optimisations": history.len() }));
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&Value::Object(results)).expect("serializes"));
    } else {
        let from = if from_shipped { " --from-shipped" } else { "" };
        let budget = budget.map_or_else(String::new, |b| format!(" --budget {b}"));
        println!("% Calibrated by `gsim calibrate --method {} --seed {seed}{budget}{from}`:", method.name());
        for l in lines {
            println!("{l}");
        }
    }
    Ok(())
}

/// Six significant digits: enough for 0.3 m/s, short enough to read.
fn round_sig(x: f64) -> f64 {
    let digits = 6 - x.abs().log10().ceil() as i32;
    let f = 10f64.powi(digits);
    (x * f).round() / f
}
