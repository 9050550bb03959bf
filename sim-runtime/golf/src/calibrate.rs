//! Calibrating the golfers: each golfer's strength constant chosen so that
//! the optimised clubhead speed with the calibration club hits the target
//! (the thesis's Table 3.1.2.1), as the scenario's `calibration` says.
//!
//! Speed grows like a power of the strength; each step fits that power
//! through the last two optimisations (log–log secant) and aims at the
//! target. Every optimisation is a [`search`] with a fixed seed, so the
//! calibration is deterministic. `from_shipped` starts each at the shipped
//! controls, the way `scripts/ship-swings.sh` refines them, so that a
//! calibration and the shipped swings agree.

use crate::search::{SearchConfig, SearchMethod, search};
use crate::study::{Study, StudyError};

/// Most optimisations per golfer.
const MAX_STEPS: usize = 8;

/// How to calibrate.
#[derive(Clone, Debug, Default)]
pub struct CalibrateConfig {
    /// Search method (CMA-ES for `from_shipped`).
    pub method: SearchMethod,
    /// Seed of every search.
    pub seed: u64,
    /// Simulations per search.
    pub budget: Option<u64>,
    /// Start every search at the golfer's shipped controls.
    pub from_shipped: bool,
}

/// One golfer's calibrated constant.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibrated {
    /// Golfer.
    pub golfer: String,
    /// The golfer's parameter set.
    pub parameter_set: String,
    /// The constant set (golfer6: `STRENGTH`).
    pub constant: String,
    /// Its value.
    pub value: f64,
    /// The optimised clubhead speed at that value (m/s).
    pub speed: f64,
    /// The target (m/s).
    pub target: f64,
    /// Optimisations run.
    pub optimisations: usize,
}

/// Calibrates every golfer of the study's calibration; `log` hears each
/// optimisation's result.
pub fn calibrate(study: &Study, config: &CalibrateConfig, log: &mut dyn FnMut(&str)) -> Result<Vec<Calibrated>, StudyError> {
    if config.from_shipped && config.method != SearchMethod::Cmaes {
        return Err(StudyError::Search("starting from the shipped controls works with CMA-ES".into()));
    }
    let cal = study.scenario().calibration.clone().ok_or_else(|| StudyError::Search("the scenario has no `calibration`".into()))?;
    let mut results = Vec::new();
    for (golfer, &target) in &cal.targets {
        let mut s = study.setup(Some(golfer), Some(&cal.club))?;
        let info = s.info();
        let k = info.constant(&cal.constant).ok_or_else(|| {
            StudyError::Search(format!("calibration: model `{}` has no constant `{}`", info.name, cal.constant))
        })?;
        let set = s.scenario.golfers.get(golfer).cloned().unwrap_or_default();
        let start = if config.from_shipped { Some(s.shipped_controls()?) } else { None };
        let search_config = SearchConfig { method: config.method, seed: config.seed, budget: config.budget, start, ..SearchConfig::default() };
        let mut x = s.constants[k];
        let mut history: Vec<(f64, f64)> = Vec::new();
        // v ∝ x^power near the answer; speed grows about like √strength.
        let mut power = 0.5;
        loop {
            // The value shipped is the one measured.
            x = round_sig(x);
            s.constants[k] = x;
            let v = search(&s, &search_config, None)?.speed;
            log(&format!("{golfer}: {} = {x:.5} gives {v:.3} m/s (target {target})", cal.constant));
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
            return Err(StudyError::Search(format!(
                "calibration of `{golfer}` did not converge: best {x} gives {v:.3} m/s, target {target} ± {}",
                cal.tolerance
            )));
        }
        results.push(Calibrated {
            golfer: golfer.clone(),
            parameter_set: set,
            constant: cal.constant.clone(),
            value: x,
            speed: v,
            target,
            optimisations: history.len(),
        });
    }
    Ok(results)
}

/// Six significant digits: enough for 0.3 m/s, short enough to read.
fn round_sig(x: f64) -> f64 {
    let digits = 6 - x.abs().log10().ceil() as i32;
    let f = 10f64.powi(digits);
    (x * f).round() / f
}
