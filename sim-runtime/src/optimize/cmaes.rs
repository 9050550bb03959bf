//! Hansen's (μ/μ_w, λ) CMA-ES with box bounds and IPOP restarts, as an
//! ask/tell optimiser.
//!
//! The thesis's GA needs hundreds of thousands of simulations; CMA-ES is the
//! standard modern alternative for a handful of continuous controls with an
//! expensive, possibly rugged objective. This is the textbook algorithm of
//! N. Hansen, "The CMA Evolution Strategy: A Tutorial" (arXiv:1604.00772):
//! weighted recombination of the best μ = ⌊λ/2⌋ of λ samples, cumulative
//! step-size adaptation (CSA), rank-one and rank-μ covariance updates, all
//! with the tutorial's default parameters ([`StrategyParameters`]). Positive
//! recombination weights only (no "active" negative update).
//!
//! * **Eigendecomposition** of C every generation by the crate's own cyclic
//!   Jacobi solver (cheap for n ≤ ~20; the controls are 4 to 8).
//! * **Box bounds**: the boundary handling of Hansen et al. (2009), as in
//!   Hansen's reference `cmaes.m`: each sample is evaluated at its projection
//!   onto the box, and its fitness for *ranking* gets the penalty
//!   `Σᵢ γᵢ (x_feasible,ᵢ − xᵢ)²`, with weights γᵢ set from the interquartile
//!   range of the population's fitness and increased while the mean lies
//!   outside the bounds and moves away from them. The update uses the
//!   unprojected samples. The [`Runner`](super::Runner) only ever sees and
//!   records feasible points and their true objective values.
//! * **Restarts (IPOP-CMA-ES**, Auger & Hansen 2005): when a run meets a
//!   termination criterion (tolFun, tolX, NoEffectAxis, NoEffectCoord,
//!   ConditionCov, TolUpSigma, stagnation, numerical trouble: see
//!   [`Cmaes`]) the strategy restarts with λ multiplied by
//!   [`CmaesConfig::population_growth`] (2), until
//!   [`CmaesConfig::max_restarts`] restarts are spent.
//! * **BIPOP** ([`RestartRegime::Bipop`], Hansen 2009, "Benchmarking a
//!   BI-population CMA-ES on the BBOB-2009 function testbed"): restarts
//!   alternate between that large-population regime and runs with a small
//!   population and step size, λ_s = ⌊λ_def (λ_l / (2 λ_def))^(U²)⌋ and
//!   σ₀·10^(−2U) with U uniform in [0, 1], whichever regime has used fewer
//!   evaluations so far. Objectives whose best basin is narrow, where large
//!   populations converge to a broad inferior one, need the small runs.
//! * **Failures** (score −∞) rank last, ties by sample index.
//!
//! Internally the strategy minimises the *cost* `−score`.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::bounds::{Bounds, ConfigError};
use super::eigen::symmetric_eigen;
use super::random::{standard_normals, stream};
use super::{
    MAX_POPULATION, Optimizer, check_finite, check_len, check_positive, check_vector,
    config_message, exact,
};

const PURPOSE_SAMPLE: u64 = 0x636D_0001;
const PURPOSE_RESTART: u64 = 0x636D_0002;
const PURPOSE_BIPOP: u64 = 0x636D_0003;

/// How restarts choose their population and step size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RestartRegime {
    /// IPOP: every restart multiplies λ by
    /// [`CmaesConfig::population_growth`].
    #[default]
    Ipop,
    /// BIPOP: IPOP restarts interleaved with small-population, small-step
    /// runs, each regime getting about half of the evaluations; only the
    /// large-population restarts count against
    /// [`CmaesConfig::max_restarts`].
    Bipop,
}

/// Where a restarted run puts its initial mean.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RestartMean {
    /// The configured initial mean, every time.
    Initial,
    /// Uniformly at random in the bounds, coordinate by coordinate (the
    /// usual IPOP practice); coordinates without two finite bounds keep the
    /// configured initial mean. The first run always starts at the
    /// configured mean.
    #[default]
    UniformInBounds,
}

/// Settings of [`Cmaes`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CmaesConfig {
    /// Initial mean x₀ (must lie in the bounds).
    #[serde(with = "exact")]
    pub mean: Vec<f64>,
    /// Initial standard deviation of each coordinate. As in `cmaes.m`, the
    /// step size starts at σ₀ = max(sigma) and C at diag((sigma/σ₀)²).
    #[serde(with = "exact")]
    pub sigma: Vec<f64>,
    /// Optional box bounds (see the module documentation).
    pub bounds: Option<Bounds>,
    /// Initial λ; `None` for the default 4 + ⌊3 ln n⌋.
    pub population_size: Option<usize>,
    /// Restarts allowed after the first run (default 9, i.e. λ up to 512×
    /// the initial one). 0 disables restarts.
    pub max_restarts: u32,
    /// Factor applied to λ at each restart (2 for IPOP; 1 restarts with the
    /// same population).
    pub population_growth: usize,
    /// Initial mean of restarted runs.
    pub restart_mean: RestartMean,
    /// Population and step size of restarted runs.
    #[serde(default)]
    pub restart_regime: RestartRegime,
    /// TolX: a run ends when σ·max(|p_c,ᵢ|, √Cᵢᵢ) < tol_x for every
    /// coordinate. Default 1e-11 × σ₀ (set by the constructors; update it
    /// if you change `sigma`).
    #[serde(with = "exact")]
    pub tol_x: f64,
    /// TolFun: a run ends when the range of the best costs of the last
    /// 10 + ⌈30n/λ⌉ generations and of all current costs is ≤ tol_fun.
    /// Default 1e-12 (in objective units: raise it for a simulated speed).
    #[serde(with = "exact")]
    pub tol_fun: f64,
    /// ConditionCov: a run ends when cond(C) > tol_condition. Default 1e14.
    #[serde(with = "exact")]
    pub tol_condition: f64,
    /// TolUpSigma: a run ends when σ/σ₀ > tol_up_sigma·√λ_max(C). Default
    /// 1e20.
    #[serde(with = "exact")]
    pub tol_up_sigma: f64,
}

impl CmaesConfig {
    /// An unbounded configuration with the given initial mean and
    /// per-coordinate standard deviations, and default everything else.
    pub fn new(mean: Vec<f64>, sigma: Vec<f64>) -> Self {
        let sigma0 = sigma.iter().copied().fold(0.0, f64::max);
        CmaesConfig {
            mean,
            sigma,
            bounds: None,
            population_size: None,
            max_restarts: 9,
            population_growth: 2,
            restart_mean: RestartMean::UniformInBounds,
            restart_regime: RestartRegime::Ipop,
            tol_x: 1e-11 * sigma0,
            tol_fun: 1e-12,
            tol_condition: 1e14,
            tol_up_sigma: 1e20,
        }
    }

    /// A configuration in the given box: mean at the middle of the bounds,
    /// sigma = 0.3 × the range of each coordinate.
    ///
    /// # Errors
    ///
    /// If a bound is infinite or a range is empty (lower = upper).
    pub fn in_bounds(bounds: Bounds) -> Result<Self, ConfigError> {
        if !bounds.is_finite() {
            return Err(ConfigError::invalid(
                "bounds",
                "default mean and sigma need finite bounds; use CmaesConfig::new",
            ));
        }
        let (lo, hi) = (bounds.lower(), bounds.upper());
        if lo.iter().zip(hi).any(|(l, h)| l >= h) {
            return Err(ConfigError::invalid(
                "bounds",
                "every range must be non-empty",
            ));
        }
        let mean = lo.iter().zip(hi).map(|(l, h)| l + 0.5 * (h - l)).collect();
        let sigma = lo.iter().zip(hi).map(|(l, h)| 0.3 * (h - l)).collect();
        let mut config = CmaesConfig::new(mean, sigma);
        config.bounds = Some(bounds);
        Ok(config)
    }

    /// Number of variables.
    pub fn dimension(&self) -> usize {
        self.mean.len()
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let n = self.dimension();
        if n == 0 {
            return Err(ConfigError::invalid(
                "mean",
                "at least one variable is needed",
            ));
        }
        if self.sigma.len() != n {
            return Err(ConfigError::DimensionMismatch {
                what: "sigma",
                expected: n,
                found: self.sigma.len(),
            });
        }
        if self.mean.iter().any(|m| !m.is_finite()) {
            return Err(ConfigError::invalid("mean", "must be finite"));
        }
        if self.sigma.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(ConfigError::invalid("sigma", "must be finite and positive"));
        }
        if let Some(b) = &self.bounds {
            b.validate_for(n)?;
            if !b.contains(&self.mean) {
                return Err(ConfigError::invalid("mean", "must lie within the bounds"));
            }
        }
        if self.population_size.is_some_and(|l| l < 2) {
            return Err(ConfigError::invalid(
                "population_size",
                "must be at least 2",
            ));
        }
        if let Some(l) = self.population_size
            && l > MAX_POPULATION
        {
            return Err(ConfigError::invalid(
                "population_size",
                format!("{l} exceeds the cap of {MAX_POPULATION} (see MAX_POPULATION)"),
            ));
        }
        if self.population_growth == 0 {
            return Err(ConfigError::invalid(
                "population_growth",
                "must be at least 1",
            ));
        }
        for (what, v) in [
            ("tol_x", self.tol_x),
            ("tol_fun", self.tol_fun),
            ("tol_condition", self.tol_condition),
            ("tol_up_sigma", self.tol_up_sigma),
        ] {
            if v.is_nan() || v < 0.0 {
                return Err(ConfigError::invalid(what, "must be non-negative"));
            }
        }
        Ok(())
    }
}

/// The strategy parameters for dimension n and population λ, with the
/// defaults of Hansen's tutorial (Table 1, positive weights only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StrategyParameters {
    /// Population size λ.
    pub lambda: usize,
    /// Number of parents μ = ⌊λ/2⌋.
    pub mu: usize,
    /// Recombination weights wᵢ ∝ ln((λ+1)/2) − ln i, i = 1..μ, summing to 1.
    #[serde(with = "exact")]
    pub weights: Vec<f64>,
    /// Variance-effective selection mass μ_eff = 1/Σwᵢ².
    #[serde(with = "exact")]
    pub mueff: f64,
    /// Cumulation constant of p_c: (4 + μ_eff/n)/(n + 4 + 2μ_eff/n).
    #[serde(with = "exact")]
    pub cc: f64,
    /// Cumulation constant of p_σ: (μ_eff + 2)/(n + μ_eff + 5).
    #[serde(with = "exact")]
    pub cs: f64,
    /// Rank-one learning rate 2/((n + 1.3)² + μ_eff).
    #[serde(with = "exact")]
    pub c1: f64,
    /// Rank-μ learning rate min(1 − c₁, 2(μ_eff − 2 + 1/μ_eff)/((n + 2)² + μ_eff)).
    #[serde(with = "exact")]
    pub cmu: f64,
    /// Step-size damping 1 + 2 max(0, √((μ_eff − 1)/(n + 1)) − 1) + c_σ.
    #[serde(with = "exact")]
    pub damps: f64,
    /// E‖N(0, I)‖ ≈ √n (1 − 1/(4n) + 1/(21n²)).
    #[serde(with = "exact")]
    pub chi_n: f64,
}

impl StrategyParameters {
    /// The default parameters for dimension `n` (≥ 1) and population
    /// `lambda` (≥ 2).
    pub fn new(n: usize, lambda: usize) -> Self {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        StrategyParameters {
            lambda,
            mu,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
        }
    }

    /// The default population size 4 + ⌊3 ln n⌋.
    pub fn default_population_size(n: usize) -> usize {
        4 + (3.0 * (n as f64).ln()).floor() as usize
    }
}

/// One finished run (the first or a restart) of [`Cmaes`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Generations completed (over the whole optimisation) when it started.
    pub start_generation: u64,
    /// Generations completed when it ended.
    pub end_generation: u64,
    /// Its population size λ.
    pub population_size: usize,
    /// The termination criterion that ended it.
    pub reason: String,
    /// Whether it was a small-population run of the BIPOP regime.
    #[serde(default)]
    pub small: bool,
}

impl RunSummary {
    /// Samples it evaluated.
    pub fn evaluations(&self) -> u64 {
        // Saturating, so that no counter, however large, can panic here.
        self.end_generation
            .saturating_sub(self.start_generation)
            .saturating_mul(self.population_size as u64)
    }
}

/// State of the boundary handling of `cmaes.m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct BoundPenalty {
    #[serde(with = "exact")]
    weights: Vec<f64>,
    #[serde(with = "exact")]
    dfithist: Vec<f64>,
    valid: bool,
    initial_phase: bool,
}

/// The state of one run of the strategy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Strategy {
    params: StrategyParameters,
    /// Generations of this run completed.
    iteration: u64,
    #[serde(with = "exact")]
    mean: Vec<f64>,
    #[serde(with = "exact")]
    prev_mean: Vec<f64>,
    #[serde(with = "exact")]
    sigma: f64,
    #[serde(with = "exact")]
    sigma0: f64,
    /// Covariance matrix, row major.
    #[serde(with = "exact")]
    c: Vec<f64>,
    /// Eigenvectors of C in the columns, row major.
    #[serde(with = "exact")]
    b: Vec<f64>,
    /// Square roots of the eigenvalues of C.
    #[serde(with = "exact")]
    d: Vec<f64>,
    #[serde(with = "exact")]
    pc: Vec<f64>,
    #[serde(with = "exact")]
    ps: Vec<f64>,
    /// Best raw cost of the last 10 + ⌈30n/λ⌉ generations (TolFun).
    #[serde(with = "exact")]
    fun_hist: Vec<f64>,
    /// Best and median raw costs over the stagnation window.
    #[serde(with = "exact")]
    best_hist: Vec<f64>,
    #[serde(with = "exact")]
    median_hist: Vec<f64>,
    penalty: BoundPenalty,
}

struct Sample {
    z: Vec<f64>,
    x: Vec<f64>,
    feasible: Vec<f64>,
}

impl Strategy {
    /// A fresh run; `sigma_scale` multiplies the configured step size.
    fn new(config: &CmaesConfig, lambda: usize, mean: Vec<f64>, sigma_scale: f64) -> Self {
        let n = mean.len();
        let largest = config.sigma.iter().copied().fold(0.0, f64::max);
        let sigma0 = sigma_scale * largest;
        let d: Vec<f64> = config.sigma.iter().map(|s| s / largest).collect();
        let mut c = vec![0.0; n * n];
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            c[i * n + i] = d[i] * d[i];
            b[i * n + i] = 1.0;
        }
        Strategy {
            params: StrategyParameters::new(n, lambda),
            iteration: 0,
            prev_mean: mean.clone(),
            mean,
            sigma: sigma0,
            sigma0,
            c,
            b,
            d,
            pc: vec![0.0; n],
            ps: vec![0.0; n],
            fun_hist: Vec::new(),
            best_hist: Vec::new(),
            median_hist: Vec::new(),
            penalty: BoundPenalty {
                weights: vec![0.0; n],
                dfithist: vec![1.0],
                valid: false,
                initial_phase: true,
            },
        }
    }

    fn n(&self) -> usize {
        self.mean.len()
    }

    fn fun_hist_len(&self) -> usize {
        let n = self.n() as f64;
        10 + (30.0 * n / self.params.lambda as f64).ceil() as usize
    }

    fn stagnation_min_len(&self) -> usize {
        let n = self.n() as f64;
        120 + (30.0 * n / self.params.lambda as f64).ceil() as usize
    }

    /// Length of the best and median histories after `iteration`
    /// generations of the run.
    fn stagnation_window(&self, iteration: u64) -> usize {
        self.stagnation_min_len()
            .max((0.2 * iteration as f64).ceil() as usize)
            .min(20_000)
    }

    /// Most entries `penalty.dfithist` reaches (`cmaes.m` keeps
    /// 20 + 3n/λ of them).
    fn dfithist_cap(&self) -> usize {
        (20.0 + 3.0 * self.n() as f64 / self.params.lambda as f64).ceil() as usize
    }

    /// The checks of [`Optimizer::validate`] for one run's state, `n` the
    /// configured dimension. `numeric` is false for the state of a finished
    /// optimiser, which keeps its last run as it ended, possibly on
    /// non-finite numbers ("numerical: ..."), and never samples again.
    fn validate(&self, n: usize, numeric: bool) -> Result<(), String> {
        // Structure first, so that nothing below can index out of range.
        check_len("strategy.mean", &self.mean, n)?;
        let p = &self.params;
        if !(2..=MAX_POPULATION).contains(&p.lambda) {
            return Err(format!(
                "strategy.params.lambda: {} is outside 2..={MAX_POPULATION} (see MAX_POPULATION)",
                p.lambda
            ));
        }
        if !(1..=p.lambda).contains(&p.mu) {
            return Err(format!(
                "strategy.params.mu: {} is outside 1..=lambda ({})",
                p.mu, p.lambda
            ));
        }
        if p.mu != p.lambda / 2 {
            return Err(format!(
                "strategy.params.mu: {} is not ⌊lambda/2⌋ = {}",
                p.mu,
                p.lambda / 2
            ));
        }
        if p.weights.is_empty() {
            return Err("strategy.params.weights: empty".into());
        }
        check_vector("strategy.params.weights", &p.weights, p.mu)?;
        // Every run uses the defaults for (n, λ) (positive, summing to 1);
        // compared with a tolerance because `ln` and `sqrt` may round
        // differently on another platform.
        let reference = StrategyParameters::new(n, p.lambda);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        for (i, (&w, &r)) in p.weights.iter().zip(&reference.weights).enumerate() {
            if !close(w, r) {
                return Err(format!(
                    "strategy.params.weights[{i}]: {w:?} differs from the default {r:?} for n = {n}, lambda = {}",
                    p.lambda
                ));
            }
        }
        for (name, value, default) in [
            ("mueff", p.mueff, reference.mueff),
            ("cc", p.cc, reference.cc),
            ("cs", p.cs, reference.cs),
            ("c1", p.c1, reference.c1),
            ("cmu", p.cmu, reference.cmu),
            ("damps", p.damps, reference.damps),
            ("chi_n", p.chi_n, reference.chi_n),
        ] {
            if !close(value, default) {
                return Err(format!(
                    "strategy.params.{name}: {value:?} differs from the default {default:?} for n = {n}, lambda = {}",
                    p.lambda
                ));
            }
        }
        let nn = n.saturating_mul(n);
        check_len("strategy.prev_mean", &self.prev_mean, n)?;
        check_len("strategy.c", &self.c, nn)?;
        check_len("strategy.b", &self.b, nn)?;
        check_len("strategy.d", &self.d, n)?;
        check_len("strategy.pc", &self.pc, n)?;
        check_len("strategy.ps", &self.ps, n)?;
        check_len("strategy.penalty.weights", &self.penalty.weights, n)?;
        // Each generation appends one entry to each history and trims it to
        // its window, so their lengths follow from the iteration count.
        let it = self.iteration;
        let expected = |cap: usize| it.min(cap as u64);
        if self.fun_hist.len() as u64 != expected(self.fun_hist_len()) {
            return Err(format!(
                "strategy.fun_hist: has {} entries, expected {} after {it} iterations",
                self.fun_hist.len(),
                expected(self.fun_hist_len())
            ));
        }
        let window = expected(self.stagnation_window(it));
        for (name, h) in [
            ("strategy.best_hist", &self.best_hist),
            ("strategy.median_hist", &self.median_hist),
        ] {
            if h.len() as u64 != window {
                return Err(format!(
                    "{name}: has {} entries, expected {window} after {it} iterations",
                    h.len()
                ));
            }
        }
        let dfithist = &self.penalty.dfithist;
        if dfithist.is_empty() || dfithist.len() > self.dfithist_cap() {
            return Err(format!(
                "strategy.penalty.dfithist: has {} entries, expected 1..={}",
                dfithist.len(),
                self.dfithist_cap()
            ));
        }
        for (name, v) in [
            ("strategy.penalty.dfithist", dfithist),
            ("strategy.penalty.weights", &self.penalty.weights),
        ] {
            if let Some(i) = v.iter().position(|x| x.is_nan() || *x < 0.0) {
                return Err(format!("{name}[{i}]: {:?} is not a non-negative number", v[i]));
            }
        }
        for (name, h) in [
            ("strategy.fun_hist", &self.fun_hist),
            ("strategy.best_hist", &self.best_hist),
            ("strategy.median_hist", &self.median_hist),
        ] {
            // Costs of failures are +∞; NaN never enters.
            if let Some(i) = h.iter().position(|x| x.is_nan()) {
                return Err(format!("{name}[{i}]: NaN"));
            }
        }
        if !numeric {
            return Ok(());
        }
        // What the termination criteria guarantee of a run that goes on.
        check_finite("strategy.mean", &self.mean)?;
        check_finite("strategy.prev_mean", &self.prev_mean)?;
        check_finite("strategy.pc", &self.pc)?;
        check_finite("strategy.ps", &self.ps)?;
        check_positive("strategy.sigma", self.sigma)?;
        check_positive("strategy.sigma0", self.sigma0)?;
        check_finite("strategy.c", &self.c)?;
        check_finite("strategy.b", &self.b)?;
        for (i, &d) in self.d.iter().enumerate() {
            check_positive(&format!("strategy.d[{i}]"), d)?;
        }
        let (c, b, d) = (&self.c, &self.b, &self.d);
        let mut largest = 0.0f64;
        for r in 0..n {
            if c[r * n + r] <= 0.0 {
                return Err(format!(
                    "strategy.c[{}]: diagonal entry {:?} is not positive",
                    r * n + r,
                    c[r * n + r]
                ));
            }
            for k in 0..n {
                if c[r * n + k] != c[k * n + r] {
                    return Err(format!(
                        "strategy.c[{}]: not symmetric ({:?} against {:?})",
                        r * n + k,
                        c[r * n + k],
                        c[k * n + r]
                    ));
                }
                largest = largest.max(c[r * n + k].abs());
            }
        }
        // B and D are the eigendecomposition of C, to the Jacobi solver's
        // accuracy (about n·ε); 1e-6 only catches edited matrices.
        for r in 0..n {
            for k in 0..n {
                let dot: f64 = (0..n).map(|i| b[i * n + r] * b[i * n + k]).sum();
                let identity = if r == k { 1.0 } else { 0.0 };
                if (dot - identity).abs() > 1e-6 {
                    return Err(format!(
                        "strategy.b: columns {r} and {k} are not orthonormal (dot product {dot:?})"
                    ));
                }
                let bdb: f64 = (0..n).map(|i| b[r * n + i] * d[i] * d[i] * b[k * n + i]).sum();
                if (bdb - c[r * n + k]).abs() > 1e-6 * largest {
                    return Err(format!(
                        "strategy.c[{}]: {:?} is not B·D²·Bᵀ = {bdb:?} (strategy.b, strategy.d)",
                        r * n + k,
                        c[r * n + k]
                    ));
                }
            }
        }
        Ok(())
    }

    /// The penalty of Hansen et al. (2009), `cmaes.m`'s "handle boundaries"
    /// block with its default `flgscale = 0`; adds it to `sel`.
    fn penalize(&mut self, bounds: &Bounds, samples: &[Sample], raw: &[f64], sel: &mut [f64]) {
        let n = self.n();
        let lambda = self.params.lambda;
        let mueff = self.params.mueff;
        let diag_c: Vec<f64> = (0..n).map(|i| self.c[i * n + i]).collect();
        let mean_diag = diag_c.iter().sum::<f64>() / n as f64;
        let pen = &mut self.penalty;

        // Fitness spread per unit squared distance: IQR / n / mean(diag C) / σ².
        // Failures (+∞) are left out: `cmaes.m` has none (it resamples NaN).
        let mut finite: Vec<f64> = raw.iter().copied().filter(|f| f.is_finite()).collect();
        finite.sort_by(f64::total_cmp);
        let mut val = if finite.is_empty() {
            f64::NAN
        } else {
            (percentile(&finite, 75.0) - percentile(&finite, 25.0))
                / n as f64
                / mean_diag
                / (self.sigma * self.sigma)
        };
        if !val.is_finite() {
            val = pen
                .dfithist
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
        } else if val == 0.0 {
            val = pen
                .dfithist
                .iter()
                .copied()
                .filter(|&v| v > 0.0)
                .fold(f64::INFINITY, f64::min);
            if !val.is_finite() {
                val = 0.0;
            }
        } else if !pen.valid {
            pen.dfithist.clear();
            pen.valid = true;
        }
        if (pen.dfithist.len() as f64) < 20.0 + 3.0 * n as f64 / lambda as f64 {
            pen.dfithist.push(val);
        } else {
            pen.dfithist.remove(0);
            pen.dfithist.push(val);
        }

        // Is the mean out of bounds? (`cmaes.m`'s `ti` is only ever tested
        // against 0, and inside the box the distance below is 0.)
        let tx = bounds.clamped(&self.mean);
        let out = self.mean.iter().zip(&tx).any(|(m, t)| m != t);
        if pen.initial_phase && out {
            let w0 = 2.0002 * median(&pen.dfithist);
            for i in (0..n).filter(|&i| bounds.is_bounded(i)) {
                pen.weights[i] = w0 / (diag_c[i] / mean_diag);
            }
            if pen.valid && self.iteration + 1 > 2 {
                pen.initial_phase = false;
            }
        }
        if out {
            let factor = 1.2f64.powf((mueff / 10.0 / n as f64).min(1.0));
            let threshold = 3.0 * (1.0f64).max((n as f64).sqrt() / mueff) * self.sigma;
            for i in 0..n {
                let dist = self.mean[i] - tx[i];
                if dist.abs() > threshold * diag_c[i].sqrt()
                    && signum0(dist) == signum0(self.mean[i] - self.prev_mean[i])
                {
                    pen.weights[i] *= factor;
                }
            }
        }
        for (k, s) in samples.iter().enumerate() {
            let p: f64 = (0..n)
                .map(|i| pen.weights[i] * (s.feasible[i] - s.x[i]).powi(2))
                .sum();
            sel[k] = raw[k] + p;
        }
    }
}

/// The CMA-ES with IPOP restarts as an ask/tell [`Optimizer`].
///
/// Each generation draws λ samples `x = m + σ B D z` with `z` standard normal
/// from the stream `(seed, generation, sample, k)`; asks return their
/// projections onto the bounds. A run ends on the first of these criteria
/// (names as in Hansen's codes):
///
/// * `tolfun`: range of recent best costs and current costs ≤ `tol_fun`
///   (checked once 10 + ⌈30n/λ⌉ generations of history exist);
/// * `tolx`: all σ·max(|p_c,ᵢ|, √Cᵢᵢ) < `tol_x`;
/// * `noeffectaxis`: adding 0.1 σ along a principal axis (axis `g mod n`)
///   does not change the mean;
/// * `noeffectcoord`: adding 0.2 σ √Cᵢᵢ to a coordinate does not change it;
/// * `conditioncov`: cond(C) > `tol_condition`;
/// * `tolupsigma`: σ/σ₀ > `tol_up_sigma`·√λ_max(C);
/// * `stagnation`: over the last max(120 + ⌈30n/λ⌉, 20 % of the run's
///   generations) generations (at most 20000), the median of the newest 30 %
///   of both the best and the median costs is no better than that of the
///   oldest 30 %;
/// * `numerical`: σ, the mean or C became non-finite or C lost positive
///   definiteness.
///
/// Then, while restarts remain, a new run starts with λ × `population_growth`,
/// σ and C reset, at the mean given by [`CmaesConfig::restart_mean`]. As in
/// `cmaes.m`, when the best and the ⌈0.1 + λ/4⌉-th best penalised costs are
/// equal (flat fitness), σ is multiplied by exp(0.2 + c_σ/d_σ), and a step
/// of σ is limited to a factor e per generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cmaes {
    config: CmaesConfig,
    seed: u64,
    generation: u64,
    run_start: u64,
    strategy: Strategy,
    /// Whether the current run is a small BIPOP run.
    #[serde(default)]
    small: bool,
    runs: Vec<RunSummary>,
    finished: Option<String>,
}

impl Cmaes {
    /// The optimiser at generation 0 of its first run.
    ///
    /// # Errors
    ///
    /// If the configuration is inconsistent (see [`CmaesConfig`]).
    pub fn new(config: CmaesConfig, seed: u64) -> Result<Self, ConfigError> {
        config.validate()?;
        let lambda = config
            .population_size
            .unwrap_or_else(|| StrategyParameters::default_population_size(config.dimension()));
        let strategy = Strategy::new(&config, lambda, config.mean.clone(), 1.0);
        Ok(Cmaes {
            config,
            seed,
            generation: 0,
            run_start: 0,
            strategy,
            small: false,
            runs: Vec::new(),
            finished: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CmaesConfig {
        &self.config
    }

    /// The master seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Generations completed (over all runs).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The parameters of the current run (λ, μ, weights, rates).
    pub fn parameters(&self) -> &StrategyParameters {
        &self.strategy.params
    }

    /// The current mean.
    pub fn mean(&self) -> &[f64] {
        &self.strategy.mean
    }

    /// The current step size σ.
    pub fn sigma(&self) -> f64 {
        self.strategy.sigma
    }

    /// The finished runs, oldest first; each but the last (if the optimiser
    /// has finished) was followed by a restart.
    pub fn runs(&self) -> &[RunSummary] {
        &self.runs
    }

    /// Restarts performed so far.
    pub fn restarts(&self) -> usize {
        if self.finished.is_some() {
            self.runs.len() - 1
        } else {
            self.runs.len()
        }
    }

    fn sample(&self) -> Vec<Sample> {
        let st = &self.strategy;
        let n = st.n();
        (0..st.params.lambda)
            .map(|k| {
                let z = standard_normals(
                    &mut stream(self.seed, self.generation, PURPOSE_SAMPLE, k as u64),
                    n,
                );
                let x: Vec<f64> = (0..n)
                    .map(|i| {
                        let y: f64 = (0..n).map(|j| st.b[i * n + j] * (st.d[j] * z[j])).sum();
                        st.mean[i] + st.sigma * y
                    })
                    .collect();
                let feasible = match &self.config.bounds {
                    Some(b) => b.clamped(&x),
                    None => x.clone(),
                };
                Sample { z, x, feasible }
            })
            .collect()
    }

    /// Checks the termination criteria after an update.
    fn termination(&self, raw: &[f64], eigenvalues: Option<&[f64]>) -> Option<String> {
        let st = &self.strategy;
        let n = st.n();
        let Some(ev) = eigenvalues else {
            return Some("numerical: covariance matrix not positive definite".into());
        };
        if !st.sigma.is_finite()
            || st.sigma <= 0.0
            || st
                .mean
                .iter()
                .chain(&st.c)
                .chain(&st.pc)
                .any(|v| !v.is_finite())
        {
            return Some("numerical: non-finite state".into());
        }
        if st.fun_hist.len() >= self.strategy.fun_hist_len() {
            let (lo, hi) = st
                .fun_hist
                .iter()
                .chain(raw)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                });
            if hi - lo <= self.config.tol_fun {
                return Some("tolfun".into());
            }
        }
        if (0..n).all(|i| st.sigma * st.pc[i].abs().max(st.c[i * n + i].sqrt()) < self.config.tol_x)
        {
            return Some("tolx".into());
        }
        let axis = (st.iteration % n as u64) as usize;
        if (0..n)
            .all(|i| st.mean[i] == st.mean[i] + 0.1 * st.sigma * st.d[axis] * st.b[i * n + axis])
        {
            return Some("noeffectaxis".into());
        }
        if (0..n).any(|i| st.mean[i] == st.mean[i] + 0.2 * st.sigma * st.c[i * n + i].sqrt()) {
            return Some("noeffectcoord".into());
        }
        let max_ev = ev.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let min_ev = ev.iter().copied().fold(f64::INFINITY, f64::min);
        if max_ev > self.config.tol_condition * min_ev {
            return Some("conditioncov".into());
        }
        if st.sigma / st.sigma0 > self.config.tol_up_sigma * max_ev.sqrt() {
            return Some("tolupsigma".into());
        }
        if st.best_hist.len() >= st.stagnation_min_len() {
            let len = st.best_hist.len();
            let w = (0.3 * len as f64).ceil() as usize;
            let stagnant = |h: &[f64]| median(&h[len - w..]) >= median(&h[..w]);
            if stagnant(&st.best_hist) && stagnant(&st.median_hist) {
                return Some("stagnation".into());
            }
        }
        None
    }

    /// Starts the next run after one ended for `reason`, or finishes.
    fn restart(&mut self, reason: &str) {
        let large: Vec<&RunSummary> = self.runs.iter().filter(|r| !r.small).collect();
        let large_lambda = large.last().map_or(self.strategy.params.lambda, |r| r.population_size);
        let large_evals: u64 = large.iter().map(|r| r.evaluations()).sum();
        let small_evals: u64 = self.runs.iter().filter(|r| r.small).map(|r| r.evaluations()).sum();
        let (lambda, sigma_scale, small) = match self.config.restart_regime {
            RestartRegime::Bipop if small_evals < large_evals => {
                let default = self
                    .config
                    .population_size
                    .unwrap_or_else(|| StrategyParameters::default_population_size(self.dimension()));
                let mut rng = stream(self.seed, self.generation, PURPOSE_BIPOP, self.runs.len() as u64);
                let u = rng.random::<f64>();
                let ratio = (0.5 * large_lambda as f64 / default as f64).max(1.0);
                let lambda = ((default as f64 * ratio.powf(u * u)).floor() as usize).max(default);
                (lambda, 10f64.powf(-2.0 * u), true)
            }
            _ => {
                if large.len() as u64 > u64::from(self.config.max_restarts) {
                    self.finished = Some(format!(
                        "{reason} (run {} of {}, λ = {})",
                        large.len(),
                        u64::from(self.config.max_restarts) + 1,
                        large_lambda
                    ));
                    return;
                }
                let lambda = large_lambda.saturating_mul(self.config.population_growth);
                if lambda > MAX_POPULATION {
                    self.finished = Some(format!(
                        "{reason} (run {} of {}, λ = {}; the next λ = {lambda} would exceed the cap of {MAX_POPULATION})",
                        large.len(),
                        u64::from(self.config.max_restarts) + 1,
                        large_lambda
                    ));
                    return;
                }
                (lambda, 1.0, false)
            }
        };
        let mean = self.restart_mean();
        self.strategy = Strategy::new(&self.config, lambda, mean, sigma_scale);
        self.small = small;
        self.run_start = self.generation;
    }

    /// λ of the first run.
    fn initial_lambda(&self) -> usize {
        self.config
            .population_size
            .unwrap_or_else(|| StrategyParameters::default_population_size(self.dimension()))
    }

    fn restart_mean(&self) -> Vec<f64> {
        let mut mean = self.config.mean.clone();
        if let (RestartMean::UniformInBounds, Some(b)) =
            (self.config.restart_mean, &self.config.bounds)
        {
            let mut rng = stream(
                self.seed,
                self.generation,
                PURPOSE_RESTART,
                self.runs.len() as u64,
            );
            for (i, m) in mean.iter_mut().enumerate() {
                let (lo, hi) = (b.lower()[i], b.upper()[i]);
                let u = rng.random::<f64>();
                if lo.is_finite() && hi.is_finite() {
                    *m = (lo + (hi - lo) * u).clamp(lo, hi);
                }
            }
        }
        mean
    }
}

impl Optimizer for Cmaes {
    fn dimension(&self) -> usize {
        self.config.dimension()
    }

    fn ask(&self) -> Vec<Vec<f64>> {
        self.sample().into_iter().map(|s| s.feasible).collect()
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) {
        let samples = self.sample();
        let lambda = samples.len();
        assert_eq!(scores.len(), lambda, "one score per candidate");
        debug_assert!(
            candidates
                .iter()
                .zip(&samples)
                .all(|(c, s)| *c == s.feasible)
        );
        let n = self.strategy.n();
        let p = self.strategy.params.clone();

        // Costs to minimise; failures (and NaN) are +∞.
        let raw: Vec<f64> = scores
            .iter()
            .map(|&s| if s.is_nan() { f64::INFINITY } else { -s })
            .collect();
        let mut sel = raw.clone();
        if let Some(bounds) = self.config.bounds.clone() {
            self.strategy.penalize(&bounds, &samples, &raw, &mut sel);
        }
        let mut order: Vec<usize> = (0..lambda).collect();
        order.sort_by(|&a, &b| sel[a].total_cmp(&sel[b]));

        let st = &mut self.strategy;
        st.iteration += 1;
        let it = st.iteration;
        let old_mean = st.mean.clone();
        let old_sigma = st.sigma;

        // Recombination.
        let mut mean = vec![0.0; n];
        let mut zmean = vec![0.0; n];
        for (w, &k) in p.weights.iter().zip(&order[..p.mu]) {
            for i in 0..n {
                mean[i] += w * samples[k].x[i];
                zmean[i] += w * samples[k].z[i];
            }
        }

        // Evolution paths.
        let cs_norm = (p.cs * (2.0 - p.cs) * p.mueff).sqrt();
        for i in 0..n {
            let bz: f64 = (0..n).map(|j| st.b[i * n + j] * zmean[j]).sum();
            st.ps[i] = (1.0 - p.cs) * st.ps[i] + cs_norm * bz;
        }
        let ps_norm = st.ps.iter().map(|v| v * v).sum::<f64>().sqrt();
        let hsig = ps_norm / (1.0 - (1.0 - p.cs).powf(2.0 * it as f64)).sqrt() / p.chi_n
            < 1.4 + 2.0 / (n as f64 + 1.0);
        let cc_norm = (p.cc * (2.0 - p.cc) * p.mueff).sqrt();
        for i in 0..n {
            let step = if hsig {
                cc_norm * (mean[i] - old_mean[i]) / old_sigma
            } else {
                0.0
            };
            st.pc[i] = (1.0 - p.cc) * st.pc[i] + step;
        }

        // Covariance matrix: rank-one and rank-μ updates.
        let artmp: Vec<Vec<f64>> = order[..p.mu]
            .iter()
            .map(|&k| {
                (0..n)
                    .map(|i| (samples[k].x[i] - old_mean[i]) / old_sigma)
                    .collect()
            })
            .collect();
        let h = if hsig { 0.0 } else { 1.0 };
        let keep = 1.0 - p.c1 - p.cmu + h * p.c1 * p.cc * (2.0 - p.cc);
        for r in 0..n {
            for c in r..n {
                let rank_mu: f64 = p
                    .weights
                    .iter()
                    .zip(&artmp)
                    .map(|(w, y)| w * y[r] * y[c])
                    .sum();
                let v = keep * st.c[r * n + c] + p.c1 * st.pc[r] * st.pc[c] + p.cmu * rank_mu;
                st.c[r * n + c] = v;
                st.c[c * n + r] = v;
            }
        }

        // Step size (change limited to a factor e, as in cmaes.m).
        st.sigma *= ((ps_norm / p.chi_n - 1.0) * p.cs / p.damps).min(1.0).exp();
        // cmaes.m's 1-based 1 + ⌈0.1 + λ/4⌉, at most λ − 1 here for λ ≥ 2.
        let kth = (0.1 + lambda as f64 / 4.0).ceil() as usize;
        if sel[order[0]].is_finite() && sel[order[0]] == sel[order[kth]] {
            st.sigma *= (0.2 + p.cs / p.damps).exp();
        }
        st.prev_mean = old_mean;
        st.mean = mean;

        // Eigendecomposition.
        let (values, vectors) = symmetric_eigen(&st.c, n);
        let eigen_ok = values.iter().all(|v| v.is_finite() && *v > 0.0)
            && vectors.iter().all(|v| v.is_finite());
        if eigen_ok {
            st.d = values.iter().map(|v| v.sqrt()).collect();
            st.b = vectors;
        }

        // Histories of raw costs.
        let mut sorted_raw = raw.clone();
        sorted_raw.sort_by(f64::total_cmp);
        st.fun_hist.push(sorted_raw[0]);
        let fun_len = st.fun_hist_len();
        if st.fun_hist.len() > fun_len {
            st.fun_hist.drain(..st.fun_hist.len() - fun_len);
        }
        st.best_hist.push(sorted_raw[0]);
        st.median_hist.push(median(&sorted_raw));
        let window = st.stagnation_window(it);
        for h in [&mut st.best_hist, &mut st.median_hist] {
            if h.len() > window {
                h.drain(..h.len() - window);
            }
        }

        self.generation += 1;
        if let Some(reason) = self.termination(&raw, eigen_ok.then_some(values.as_slice())) {
            self.runs.push(RunSummary {
                start_generation: self.run_start,
                end_generation: self.generation,
                population_size: lambda,
                reason: reason.clone(),
                small: self.small,
            });
            self.restart(&reason);
        }
    }

    fn finished(&self) -> Option<String> {
        self.finished.clone()
    }

    fn validate(&self) -> Result<(), String> {
        let config = &self.config;
        if let Some(b) = &config.bounds {
            b.validate().map_err(|e| format!("config.bounds: {e}"))?;
        }
        config.validate().map_err(|e| config_message("config", &e))?;
        let n = config.dimension();
        let initial = self.initial_lambda();
        let ipop = config.restart_regime == RestartRegime::Ipop;
        // The runs tile the generations [0, run_start) without gaps, the
        // large ones growing λ by `population_growth` each time.
        let mut end = 0u64;
        let mut last_large: Option<usize> = None;
        let mut large_runs = 0u64;
        for (i, r) in self.runs.iter().enumerate() {
            let f = format!("runs[{i}]");
            if r.start_generation != end {
                return Err(format!(
                    "{f}.start_generation: {} but the run before ended at generation {end}",
                    r.start_generation
                ));
            }
            if r.end_generation <= r.start_generation {
                return Err(format!(
                    "{f}.end_generation: {} is not after start_generation {}",
                    r.end_generation, r.start_generation
                ));
            }
            if !(2..=MAX_POPULATION).contains(&r.population_size) {
                return Err(format!(
                    "{f}.population_size: {} is outside 2..={MAX_POPULATION}",
                    r.population_size
                ));
            }
            if r.small {
                if ipop || i == 0 {
                    return Err(format!(
                        "{f}.small: a small-population run {}",
                        if ipop { "in the IPOP regime" } else { "as the first run" }
                    ));
                }
            } else {
                let expected = last_large.map_or(initial, |l| l.saturating_mul(config.population_growth));
                if r.population_size != expected {
                    return Err(format!(
                        "{f}.population_size: {} but the restart schedule gives {expected}",
                        r.population_size
                    ));
                }
                last_large = Some(r.population_size);
                large_runs += 1;
            }
            end = r.end_generation;
        }
        // `restart` starts another large run only while at most
        // `max_restarts` have ended: one under way is the next, so it counts
        // too. A small run (BIPOP) may follow the last large one.
        let allowed = u64::from(config.max_restarts) + 1;
        let counted = large_runs + u64::from(self.finished.is_none() && !self.small);
        if counted > allowed {
            return Err(format!(
                "runs: {large_runs} large-population runs ended{}, more than config.max_restarts + 1 = {allowed}",
                if counted > large_runs { " and another under way" } else { "" }
            ));
        }
        if self.small && (ipop || self.runs.is_empty()) {
            return Err("small: a small-population run without a preceding large one in the BIPOP regime".into());
        }
        let lambda = self.strategy.params.lambda;
        match (&self.finished, self.runs.last()) {
            (Some(_), None) => return Err("finished: set, but no run has ended".into()),
            (Some(_), Some(last)) => {
                // Finishing keeps the last run's state as it ended.
                if self.run_start != last.start_generation || self.generation != last.end_generation {
                    return Err(format!(
                        "run_start, generation: {} and {} are not those of the last run ({} to {})",
                        self.run_start, self.generation, last.start_generation, last.end_generation
                    ));
                }
                if lambda != last.population_size {
                    return Err(format!(
                        "strategy.params.lambda: {lambda} but the last run had {}",
                        last.population_size
                    ));
                }
            }
            (None, _) => {
                if self.run_start != end {
                    return Err(format!(
                        "run_start: {} but the last run ended at generation {end}",
                        self.run_start
                    ));
                }
                let expected = last_large.map_or(initial, |l| l.saturating_mul(config.population_growth));
                if !self.small && lambda != expected {
                    return Err(format!(
                        "strategy.params.lambda: {lambda} but the restart schedule gives {expected}"
                    ));
                }
            }
        }
        if self.run_start.checked_add(self.strategy.iteration) != Some(self.generation) {
            return Err(format!(
                "strategy.iteration: {} is not generation - run_start = {} - {}",
                self.strategy.iteration, self.generation, self.run_start
            ));
        }
        // `tell` adds one to the counters.
        if self.generation == u64::MAX {
            return Err("generation: at the largest u64".into());
        }
        self.strategy.validate(n, self.finished.is_none())
    }
}

fn signum0(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Median of the values (sorted internally; the mean of the two middle
/// values for an even count).
fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// `cmaes.m`'s `myprctile` of sorted values: percentiles at 100(i − 0.5)/N,
/// linear interpolation between them, clamped to the extremes.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    let nf = n as f64;
    if p <= 100.0 * 0.5 / nf {
        return sorted[0];
    }
    if p >= 100.0 * (nf - 0.5) / nf {
        return sorted[n - 1];
    }
    let at = |i: usize| 100.0 * (i as f64 + 0.5) / nf;
    let i = (0..n).rev().find(|&i| p > at(i)).unwrap_or(0);
    sorted[i] + (sorted[i + 1] - sorted[i]) * (p - at(i)) / (at(i + 1) - at(i))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::{Direction, Report, Runner, StopReason};
    use std::sync::atomic::{AtomicBool, Ordering};

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    const SHIFT: f64 = 1.2345;

    fn rastrigin(x: &[f64]) -> f64 {
        10.0 * x.len() as f64
            + x.iter()
                .map(|v| {
                    let z = v - SHIFT;
                    z * z - 10.0 * (2.0 * std::f64::consts::PI * z).cos()
                })
                .sum::<f64>()
    }

    fn minimise(
        cmaes: Cmaes,
        f: impl Fn(&[f64]) -> f64 + Sync,
        target: Option<f64>,
        budget: u64,
    ) -> Report {
        let mut runner = Runner::new(cmaes)
            .with_direction(Direction::Minimize)
            .with_max_evaluations(budget);
        if let Some(t) = target {
            runner = runner.with_target(t);
        }
        runner.run(|x: &[f64]| Some(f(x))).unwrap()
    }

    /// The accessors report the optimiser's state: its seed, the
    /// generations told so far, the current mean and step size.
    #[test]
    fn accessors_report_the_state() {
        let mut cm = Cmaes::new(CmaesConfig::new(vec![1.0, -2.0, 0.5], vec![0.3; 3]), 42).unwrap();
        assert_eq!((cm.seed(), cm.generation(), cm.restarts()), (42, 0, 0));
        assert_eq!(cm.mean(), &[1.0, -2.0, 0.5]);
        assert_eq!(cm.sigma(), 0.3);
        for g in 1..=3 {
            let xs = cm.ask();
            let scores: Vec<f64> = xs.iter().map(|x| -sphere(x)).collect();
            cm.tell(&xs, &scores);
            assert_eq!(cm.generation(), g);
        }
        assert_eq!(cm.mean(), cm.strategy.mean.as_slice());
        assert_ne!(cm.mean(), &[1.0, -2.0, 0.5]);
        assert_eq!(cm.sigma(), cm.strategy.sigma);
        assert_eq!(cm.seed(), 42);
    }

    /// The raw-cost histories keep their windows: full before a
    /// generation, full after it, the oldest entry dropped and the
    /// generation's best (and median) appended.
    #[test]
    fn histories_keep_their_windows() {
        let mut config = CmaesConfig::new(vec![1.0, -2.0, 0.5], vec![0.3; 3]);
        config.max_restarts = 0;
        let mut cm = Cmaes::new(config, 5).unwrap();
        // At iteration 1001 the stagnation window is ⌈0.2·1001⌉ = 201 and
        // stays so at 1002.
        cm.generation = 1001;
        let st = &mut cm.strategy;
        st.iteration = 1001;
        let (fun_len, window) = (st.fun_hist_len(), st.stagnation_window(1001));
        assert_eq!((fun_len, window), (23, 201));
        // Improving, widely spread costs: no criterion fires.
        st.fun_hist = (0..fun_len).map(|k| 1e6 - k as f64).collect();
        st.best_hist = (0..window).map(|k| 1e6 - 10.0 * k as f64).collect();
        st.median_hist = (0..window).map(|k| 2e6 - 10.0 * k as f64).collect();
        let xs = cm.ask();
        let costs: Vec<f64> = (0..xs.len()).map(|k| 1e3 + k as f64).collect();
        let scores: Vec<f64> = costs.iter().map(|c| -c).collect();
        cm.tell(&xs, &scores);
        assert!(cm.runs().is_empty(), "{:?}", cm.runs());
        let st = &cm.strategy;
        assert_eq!(st.fun_hist.len(), fun_len);
        assert_eq!((st.fun_hist[0], st.fun_hist[fun_len - 1]), (1e6 - 1.0, 1e3));
        assert_eq!(st.best_hist.len(), window);
        assert_eq!((st.best_hist[0], st.best_hist[window - 1]), (1e6 - 10.0, 1e3));
        assert_eq!(st.median_hist.len(), window);
        assert_eq!((st.median_hist[0], st.median_hist[window - 1]), (2e6 - 10.0, 1e3 + 3.0));
    }

    /// A covariance matrix that the update leaves indefinite ends the run
    /// as numerical, keeping B and D as they were.
    #[test]
    fn an_indefinite_covariance_ends_the_run() {
        let mut config = CmaesConfig::new(vec![0.0, 0.0], vec![1.0; 2]);
        config.max_restarts = 0;
        let mut cm = Cmaes::new(config, 2).unwrap();
        let xs = cm.ask();
        // Eigenvalues 3 and −1, which the update scales by 1 − c1 − cμ
        // and adds less than that to.
        cm.strategy.c = vec![1.0, 2.0, 2.0, 1.0];
        let (b, d) = (cm.strategy.b.clone(), cm.strategy.d.clone());
        let scores: Vec<f64> = xs.iter().map(|x| -sphere(x)).collect();
        cm.tell(&xs, &scores);
        assert_eq!(cm.finished().as_deref(), Some("numerical: covariance matrix not positive definite (run 1 of 1, λ = 6)"));
        assert_eq!((&cm.strategy.b, &cm.strategy.d), (&b, &d));
    }

    #[test]
    fn default_parameters() {
        assert_eq!(StrategyParameters::default_population_size(4), 8);
        assert_eq!(StrategyParameters::default_population_size(8), 10);
        assert_eq!(StrategyParameters::default_population_size(1), 4);
        let p = StrategyParameters::new(4, 8);
        assert_eq!(p.mu, 4);
        assert!((p.weights.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(p.weights.windows(2).all(|w| w[0] > w[1]));
        // Reference values for n = 4, λ = 8 (μ_eff computed independently).
        assert!(
            (p.mueff - 2.600_178_826_113_18).abs() < 1e-12,
            "{}",
            p.mueff
        );
        assert!((p.cs - (p.mueff + 2.0) / (p.mueff + 9.0)).abs() < 1e-15);
        assert!((p.c1 - 2.0 / (5.3f64.powi(2) + p.mueff)).abs() < 1e-15);
        assert!(p.c1 + p.cmu <= 1.0 && p.cmu > 0.0);
        assert!((p.chi_n - 2.0 * (1.0 - 1.0 / 16.0 + 1.0 / 336.0)).abs() < 1e-15);
        let p = StrategyParameters::new(8, 2);
        assert_eq!((p.mu, p.weights.clone()), (1, vec![1.0]));
    }

    #[test]
    fn config_defaults_and_validation() {
        let b = Bounds::new(vec![0.0, -1.0], vec![0.5, 3.0]).unwrap();
        let c = CmaesConfig::in_bounds(b).unwrap();
        assert_eq!(c.mean, vec![0.25, 1.0]);
        assert_eq!(c.sigma, vec![0.3 * 0.5, 0.3 * 4.0]);
        assert_eq!(c.tol_x, 1e-11 * 1.2);
        assert!(CmaesConfig::in_bounds(Bounds::uniform(2, 0.0, f64::INFINITY).unwrap()).is_err());
        assert!(Cmaes::new(CmaesConfig::new(vec![0.0; 3], vec![1.0; 2]), 0).is_err());
        assert!(Cmaes::new(CmaesConfig::new(vec![0.0; 3], vec![0.0; 3]), 0).is_err());
        let mut c = CmaesConfig::new(vec![2.0; 2], vec![1.0; 2]);
        c.bounds = Some(Bounds::uniform(2, -1.0, 1.0).unwrap());
        assert!(Cmaes::new(c, 0).is_err(), "mean outside the bounds");
        let cm = Cmaes::new(
            CmaesConfig::new(vec![0.0; 5], vec![1.0, 2.0, 1.0, 1.0, 1.0]),
            0,
        )
        .unwrap();
        assert_eq!(cm.sigma(), 2.0);
        assert_eq!(cm.ask().len(), 8);
        assert_eq!(cm.ask(), cm.ask());
        // Each limit at its edge, on both sides.
        let with = |edit: &dyn Fn(&mut CmaesConfig)| {
            let mut c = CmaesConfig::new(vec![0.0; 2], vec![1.0; 2]);
            edit(&mut c);
            c.validate()
        };
        for (lambda, ok) in [(0, false), (1, false), (2, true), (MAX_POPULATION, true), (MAX_POPULATION + 1, false)] {
            assert_eq!(with(&|c| c.population_size = Some(lambda)).is_ok(), ok, "population_size {lambda}");
        }
        for (growth, ok) in [(0, false), (1, true)] {
            assert_eq!(with(&|c| c.population_growth = growth).is_ok(), ok, "population_growth {growth}");
        }
        for (v, ok) in [(-1e-300, false), (0.0, true), (f64::NAN, false), (f64::INFINITY, true)] {
            assert_eq!(with(&|c| c.tol_x = v).is_ok(), ok, "tol_x {v}");
            assert_eq!(with(&|c| c.tol_fun = v).is_ok(), ok, "tol_fun {v}");
            assert_eq!(with(&|c| c.tol_condition = v).is_ok(), ok, "tol_condition {v}");
            assert_eq!(with(&|c| c.tol_up_sigma = v).is_ok(), ok, "tol_up_sigma {v}");
        }
        // The mean on a bound is inside.
        assert!(with(&|c| c.bounds = Some(Bounds::uniform(2, 0.0, 1.0).unwrap())).is_ok());
    }

    #[test]
    fn percentile_and_median() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 25.0), 1.5);
        assert_eq!(percentile(&v, 75.0), 3.5);
        assert_eq!(percentile(&v, 10.0), 1.0);
        // Knots at 12.5, 37.5, 62.5, 87.5; clamped outside them.
        assert_eq!(percentile(&v, 12.5), 1.0);
        assert!((percentile(&v, 30.0) - 1.7).abs() < 1e-15);
        assert_eq!(percentile(&v, 50.0), 2.5);
        assert_eq!(percentile(&v, 87.5), 4.0);
        assert_eq!(percentile(&v, 90.0), 4.0);
        assert_eq!(percentile(&v, 100.0), 4.0);
        assert_eq!(percentile(&[5.0], 75.0), 5.0);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }

    #[test]
    fn sphere_to_1e8_in_4_to_8_dimensions() {
        for n in [4, 6, 8] {
            for seed in 0..3 {
                let mut c = CmaesConfig::new(vec![3.0; n], vec![2.0; n]);
                c.max_restarts = 0;
                let report = minimise(Cmaes::new(c, seed).unwrap(), sphere, None, 1_000_000);
                assert!(
                    matches!(report.stop_reason, StopReason::Finished(_)),
                    "{:?}",
                    report.stop_reason
                );
                let best = report.best.unwrap();
                assert!(
                    best.objective < 1e-8,
                    "n={n} seed={seed}: {}",
                    best.objective
                );
            }
        }
    }

    #[test]
    fn rosenbrock_to_1e8_in_4_and_8_dimensions() {
        for n in [4, 8] {
            for seed in 0..3 {
                let c = CmaesConfig::new(vec![0.0; n], vec![0.5; n]);
                let report = minimise(
                    Cmaes::new(c, seed).unwrap(),
                    rosenbrock,
                    Some(1e-10),
                    1_000_000,
                );
                let best = report.best.unwrap();
                assert!(
                    best.objective < 1e-8,
                    "n={n} seed={seed}: {} {:?}",
                    best.objective,
                    report.stop_reason
                );
                assert!(
                    best.x.iter().all(|v| (v - 1.0).abs() < 1e-3),
                    "{:?}",
                    best.x
                );
            }
        }
    }

    /// The ellipsoid with condition 1e6: only a learned covariance makes it
    /// as easy as the sphere.
    fn ellipsoid(x: &[f64]) -> f64 {
        let n = x.len() as f64;
        x.iter().enumerate().map(|(i, v)| 1e6f64.powf(i as f64 / (n - 1.0)) * v * v).sum()
    }

    /// Evaluations to reach `target` from `mean` with spread `sigma`, one
    /// run (no restarts) per seed 0..11; the median.
    fn median_evaluations(f: fn(&[f64]) -> f64, n: usize, mean: f64, sigma: f64, target: f64) -> f64 {
        let evals: Vec<f64> = (0..11)
            .map(|seed| {
                let mut c = CmaesConfig::new(vec![mean; n], vec![sigma; n]);
                c.max_restarts = 0;
                let report = minimise(Cmaes::new(c, seed).unwrap(), f, Some(target), 200_000);
                let best = report.best.unwrap().objective;
                // A run that stops short (Rosenbrock's local minimum) counts
                // as the whole budget: the median still says how fast it is.
                if best <= target { report.evaluations as f64 } else { 200_000.0 }
            })
            .collect();
        median(&evals)
    }

    /// How many evaluations CMA-ES needs is part of what it is: dropping
    /// its rank-one covariance update leaves every test of *whether* it
    /// converges passing but costs 1.7–2× the evaluations on Rosenbrock and
    /// the ellipsoid (measured: 8 490 and 7 710). The references are the
    /// medians of Hansen's pycma (4.6, scripts/pycma-reference.py: `CMA_active=False`, the same start,
    /// spread, population and target, seeds 1–11): 1 450, 4 260 and 4 350;
    /// this implementation's are 1 520, 4 440 and 4 250. The band is ±20%.
    #[test]
    fn evaluations_to_converge_stay_in_their_bands() {
        let mut outside = Vec::new();
        for (name, f, n, mean, sigma, reference) in [
            ("sphere 8-D", sphere as fn(&[f64]) -> f64, 8, 3.0, 2.0, SPHERE8),
            ("ellipsoid 8-D", ellipsoid, 8, 3.0, 2.0, ELLIPSOID8),
            ("rosenbrock 8-D", rosenbrock, 8, 0.0, 0.5, ROSENBROCK8),
        ] {
            let got = median_evaluations(f, n, mean, sigma, 1e-10);
            eprintln!("{name}: median {got} evaluations to 1e-10 (pycma {reference})");
            if !(0.8 * reference..=1.2 * reference).contains(&got) {
                outside.push(format!("{name}: median {got} evaluations, pycma {reference}"));
            }
        }
        assert!(outside.is_empty(), "outside the bands: {outside:?}");
    }

    const SPHERE8: f64 = 1450.0;
    const ELLIPSOID8: f64 = 4260.0;
    const ROSENBROCK8: f64 = 4350.0;

    #[test]
    fn ipop_finds_the_global_minimum_of_rastrigin_4d() {
        let mut successes = 0;
        let mut restarts = Vec::new();
        for seed in 0..10 {
            let c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
            let mut runner = Runner::new(Cmaes::new(c, seed).unwrap())
                .with_direction(Direction::Minimize)
                .with_target(1e-9)
                .with_max_evaluations(400_000);
            let report = runner.run(|x: &[f64]| Some(rastrigin(x))).unwrap();
            restarts.push(runner.optimizer().restarts());
            if report.stop_reason == StopReason::TargetReached {
                successes += 1;
                let best = report.best.unwrap();
                assert!(best.x.iter().all(|v| (v - SHIFT).abs() < 1e-4));
            }
        }
        assert!(
            successes >= 8,
            "{successes}/10 successes, restarts {restarts:?}"
        );
    }

    #[test]
    fn bipop_finds_the_global_minimum_of_rastrigin_4d_and_splits_its_budget() {
        let mut successes = 0;
        for seed in 0..10 {
            let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
            c.restart_regime = RestartRegime::Bipop;
            let mut runner = Runner::new(Cmaes::new(c, seed).unwrap())
                .with_direction(Direction::Minimize)
                .with_target(1e-9)
                .with_max_evaluations(400_000);
            let report = runner.run(|x: &[f64]| Some(rastrigin(x))).unwrap();
            if report.stop_reason == StopReason::TargetReached {
                successes += 1;
            }
        }
        assert!(successes >= 8, "{successes}/10 successes");

        // Without a target: the small runs take about as many evaluations
        // as the large ones, have at least the default λ and never more
        // than half the largest one; only large runs grow λ.
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
        c.restart_regime = RestartRegime::Bipop;
        c.max_restarts = 4;
        c.tol_fun = 1e-6;
        let mut runner = Runner::new(Cmaes::new(c, 3).unwrap()).with_direction(Direction::Minimize);
        let report = runner.run(|x: &[f64]| Some(rastrigin(x))).unwrap();
        assert!(matches!(report.stop_reason, StopReason::Finished(_)));
        let runs = runner.optimizer().runs();
        let large: Vec<usize> = runs.iter().filter(|r| !r.small).map(|r| r.population_size).collect();
        assert_eq!(large, vec![8, 16, 32, 64, 128]);
        let small: Vec<&RunSummary> = runs.iter().filter(|r| r.small).collect();
        assert!(!small.is_empty());
        for (i, r) in runs.iter().enumerate().filter(|(_, r)| r.small) {
            let before = runs[..i].iter().filter(|r| !r.small).map(|r| r.population_size).max().unwrap();
            assert!(r.population_size >= 8 && r.population_size <= (before / 2).max(8), "{r:?}");
        }
        let (l, s): (u64, u64) = (
            runs.iter().filter(|r| !r.small).map(RunSummary::evaluations).sum(),
            small.iter().map(|r| r.evaluations()).sum(),
        );
        assert_eq!(l + s, report.evaluations);
        assert!(s > l / 4, "small runs {s} of {} evaluations", l + s);
    }

    #[test]
    fn restarts_double_the_population() {
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
        c.max_restarts = 3;
        c.tol_fun = 1e-6;
        let mut runner = Runner::new(Cmaes::new(c, 1).unwrap()).with_direction(Direction::Minimize);
        let report = runner.run(|x: &[f64]| Some(rastrigin(x))).unwrap();
        assert!(matches!(report.stop_reason, StopReason::Finished(_)));
        let runs = runner.optimizer().runs();
        assert_eq!(
            runs.iter().map(|r| r.population_size).collect::<Vec<_>>(),
            vec![8, 16, 32, 64]
        );
        assert!(
            runs.windows(2)
                .all(|w| w[0].end_generation == w[1].start_generation)
        );
        assert_eq!(runs.last().unwrap().end_generation, report.generations);
        let evals: u64 = runs
            .iter()
            .map(|r| (r.end_generation - r.start_generation) * r.population_size as u64)
            .sum();
        assert_eq!(evals, report.evaluations);
        assert_eq!(runner.optimizer().restarts(), 3);
    }

    #[test]
    fn optimum_on_the_boundary() {
        let bounds = Bounds::uniform(4, -1.0, 1.0).unwrap();
        let outside = AtomicBool::new(false);
        let mut c = CmaesConfig::in_bounds(bounds.clone()).unwrap();
        c.max_restarts = 0;
        let report = Runner::new(Cmaes::new(c, 3).unwrap())
            .with_direction(Direction::Minimize)
            .with_max_evaluations(100_000)
            .run(|x: &[f64]| {
                if !bounds.contains(x) {
                    outside.store(true, Ordering::SeqCst);
                }
                Some(x.iter().map(|v| (v - 2.0).powi(2)).sum::<f64>())
            })
            .unwrap();
        assert!(
            !outside.load(Ordering::SeqCst),
            "a candidate outside the bounds was evaluated"
        );
        let best = report.best.unwrap();
        assert!((best.objective - 4.0).abs() < 1e-10, "{}", best.objective);
        assert!(
            best.x.iter().all(|&v| v == 1.0 || (v - 1.0).abs() < 1e-10),
            "{:?}",
            best.x
        );
        // One-sided bound in one coordinate, optimum partly on it.
        let b = Bounds::new(vec![0.5, f64::NEG_INFINITY, 0.0], vec![f64::INFINITY; 3]).unwrap();
        let mut c = CmaesConfig::new(vec![1.0, 1.0, 1.0], vec![0.3; 3]);
        c.bounds = Some(b);
        let report = minimise(
            Cmaes::new(c, 0).unwrap(),
            sphere,
            Some(0.25 + 1e-12),
            100_000,
        );
        assert_eq!(report.stop_reason, StopReason::TargetReached);
    }

    #[test]
    fn failing_region_scores_worst_and_run_completes() {
        let mut c = CmaesConfig::new(vec![2.0; 4], vec![1.0; 4]);
        c.max_restarts = 0;
        let report = Runner::new(Cmaes::new(c, 8).unwrap())
            .with_direction(Direction::Minimize)
            .with_max_evaluations(200_000)
            .run(|x: &[f64]| (x[0] > -0.3 && x[1] < 2.5).then(|| sphere(x)))
            .unwrap();
        assert!(matches!(report.stop_reason, StopReason::Finished(_)));
        assert!(report.failures > 0);
        let best = report.best.unwrap();
        assert!(best.objective < 1e-8, "{}", best.objective);
        // Everything failing: the run still ends (through restarts) without panicking.
        let mut c = CmaesConfig::new(vec![0.0; 4], vec![1.0; 4]);
        c.max_restarts = 2;
        let report = Runner::new(Cmaes::new(c, 1).unwrap())
            .with_max_evaluations(50_000)
            .run(|_: &[f64]| None)
            .unwrap();
        assert_eq!(report.failures, report.evaluations);
        assert!(report.best.is_none());
    }

    fn small_run(seed: u64) -> Report {
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(5, -5.12, 5.12).unwrap()).unwrap();
        c.tol_fun = 1e-4;
        c.max_restarts = 2;
        Runner::new(Cmaes::new(c, seed).unwrap())
            .with_direction(Direction::Minimize)
            .with_max_evaluations(20_000)
            .run(|x: &[f64]| (x[2] < 4.0).then(|| rastrigin(x)))
            .unwrap()
    }

    #[test]
    fn identical_across_thread_counts() {
        crate::optimize::assert_same_on_any_thread_count(small_run, 42);
    }

    #[test]
    fn state_round_trips_through_json_exactly() {
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
        c.max_restarts = 3;
        let mut cm = Cmaes::new(c, 5).unwrap();
        for _ in 0..40 {
            let xs = cm.ask();
            let scores: Vec<f64> = xs.iter().map(|x| -rastrigin(x)).collect();
            cm.tell(&xs, &scores);
        }
        let json = serde_json::to_string(&cm).unwrap();
        let back: Cmaes = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cm);
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        assert_eq!(back.ask(), cm.ask());
    }

    /// A checkpoint of a bounded 4-dimensional CMA-ES, `after` generations
    /// into its second run (the first restart), in the given regime.
    fn cmaes_checkpoint(dir: &std::path::Path, regime: RestartRegime, after: u64) -> serde_json::Value {
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
        c.tol_fun = 1e-4;
        c.max_restarts = 2;
        c.restart_regime = regime;
        let objective = |x: &[f64]| (x[2] < 4.0).then(|| rastrigin(x));
        let mut probe = Runner::new(Cmaes::new(c.clone(), 3).unwrap())
            .with_direction(Direction::Minimize)
            .with_max_evaluations(20_000);
        probe.run(objective).unwrap();
        let first_restart = probe.optimizer().runs()[0].end_generation;
        let path = dir.join("cmaes.json");
        Runner::new(Cmaes::new(c, 3).unwrap())
            .with_direction(Direction::Minimize)
            .with_checkpoint(&path)
            .with_max_generations(first_restart + after)
            .run(objective)
            .unwrap();
        crate::optimize::runner::testing::load(&path)
    }

    #[test]
    fn tampered_checkpoints_are_located_errors() {
        use crate::optimize::runner::testing::{assert_invalid, temp_dir};
        use serde_json::json;
        let dir = temp_dir("cmaes-tamper");
        let original = cmaes_checkpoint(&dir, RestartRegime::Ipop, 5);
        assert_eq!(original["optimizer"]["runs"].as_array().unwrap().len(), 1);
        let check = |field: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            assert_invalid::<Cmaes>(&original, &dir, field, |j| edit(&mut j["optimizer"]));
        };
        // Configuration.
        check("optimizer.config.bounds", &|o| {
            o["config"]["bounds"]["lower"][1] = json!("6");
        });
        check("optimizer.config.bounds", &|o| {
            o["config"]["bounds"]["lower"].as_array_mut().unwrap().pop();
        });
        check("optimizer.config.sigma", &|o| {
            o["config"]["sigma"].as_array_mut().unwrap().pop();
        });
        check("optimizer.config.sigma", &|o| o["config"]["sigma"][0] = json!("-1"));
        check("optimizer.config.mean", &|o| o["config"]["mean"][0] = json!("7"));
        check("optimizer.config.population_size", &|o| {
            o["config"]["population_size"] = json!(1_000_000_000_000u64);
        });
        check("optimizer.config.population_growth", &|o| o["config"]["population_growth"] = json!(0));
        check("optimizer.config.tol_fun", &|o| o["config"]["tol_fun"] = json!("NaN"));
        // Strategy parameters.
        check("optimizer.strategy.params.lambda", &|o| {
            o["strategy"]["params"]["lambda"] = json!(1_000_000_000_000u64);
        });
        check("optimizer.strategy.params.lambda", &|o| o["strategy"]["params"]["lambda"] = json!(1));
        check("optimizer.strategy.params.mu", &|o| {
            let lambda = o["strategy"]["params"]["lambda"].as_u64().unwrap();
            o["strategy"]["params"]["mu"] = json!(lambda + 1);
        });
        check("optimizer.strategy.params.mu", &|o| o["strategy"]["params"]["mu"] = json!(0));
        check("optimizer.strategy.params.weights", &|o| o["strategy"]["params"]["weights"] = json!([]));
        check("optimizer.strategy.params.weights", &|o| {
            o["strategy"]["params"]["weights"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.params.weights[0]", &|o| o["strategy"]["params"]["weights"][0] = json!("NaN"));
        check("optimizer.strategy.params.weights", &|o| o["strategy"]["params"]["weights"][0] = json!("0.9"));
        check("optimizer.strategy.params.cs", &|o| o["strategy"]["params"]["cs"] = json!("0.9"));
        check("optimizer.strategy.params.damps", &|o| o["strategy"]["params"]["damps"] = json!("-1"));
        // Strategy state.
        check("optimizer.strategy.sigma", &|o| o["strategy"]["sigma"] = json!("NaN"));
        check("optimizer.strategy.sigma", &|o| o["strategy"]["sigma"] = json!("-0.5"));
        check("optimizer.strategy.sigma0", &|o| o["strategy"]["sigma0"] = json!("0"));
        check("optimizer.strategy.mean", &|o| {
            o["strategy"]["mean"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.mean[2]", &|o| o["strategy"]["mean"][2] = json!("inf"));
        check("optimizer.strategy.c", &|o| {
            o["strategy"]["c"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.c[1]", &|o| o["strategy"]["c"][1] = json!("0.123"));
        check("optimizer.strategy.c[5]", &|o| o["strategy"]["c"][5] = json!("-1"));
        check("optimizer.strategy.b", &|o| o["strategy"]["b"][0] = json!("3"));
        check("optimizer.strategy.d[0]", &|o| o["strategy"]["d"][0] = json!("0"));
        check("optimizer.strategy.d", &|o| {
            o["strategy"]["d"].as_array_mut().unwrap().push(json!("1"));
        });
        check("optimizer.strategy.pc", &|o| {
            o["strategy"]["pc"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.ps[0]", &|o| o["strategy"]["ps"][0] = json!("NaN"));
        check("optimizer.strategy.fun_hist", &|o| {
            o["strategy"]["fun_hist"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.median_hist", &|o| {
            o["strategy"]["median_hist"].as_array_mut().unwrap().pop();
        });
        check("optimizer.strategy.best_hist[0]", &|o| o["strategy"]["best_hist"][0] = json!("NaN"));
        check("optimizer.strategy.penalty.dfithist", &|o| o["strategy"]["penalty"]["dfithist"] = json!([]));
        check("optimizer.strategy.penalty.weights", &|o| {
            o["strategy"]["penalty"]["weights"].as_array_mut().unwrap().pop();
        });
        // Counters and runs.
        check("optimizer.strategy.iteration", &|o| o["strategy"]["iteration"] = json!(2));
        check("optimizer.strategy.iteration", &|o| o["generation"] = json!(1));
        check("optimizer.run_start", &|o| o["run_start"] = json!(0));
        check("optimizer.runs[0].end_generation", &|o| o["runs"][0]["end_generation"] = json!(0));
        check("optimizer.runs[0].population_size", &|o| o["runs"][0]["population_size"] = json!(9));
        check("optimizer.runs[0].small", &|o| o["runs"][0]["small"] = json!(true));
        check("optimizer.small", &|o| o["small"] = json!(true));
        check("optimizer.finished", &|o| {
            o["finished"] = json!("done");
            o["runs"] = json!([]);
        });
        // The runner's own state, with this optimiser's dimension.
        let check = |field: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            assert_invalid::<Cmaes>(&original, &dir, field, |j| edit(&mut j["state"]));
        };
        check("state.best.objective", &|s| s["best"]["objective"] = json!("-1e300"));
        check("state.best.objective", &|s| s["best"]["objective"] = json!("NaN"));
        check("state.best.x", &|s| {
            s["best"]["x"].as_array_mut().unwrap().extend([json!("0"), json!("0"), json!("0")]);
        });
        check("state.failures", &|s| s["failures"] = json!(s["evaluations"].as_u64().unwrap() + 1));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The checkpoint checks at their limits: the penalty history full (its
    /// cap accepted, one entry more refused), its entries and the penalty
    /// weights non-negative numbers, the strategy weights within 1e-9
    /// (relative) of the defaults, and B·D²·Bᵀ = C to 1e-6 of C's largest
    /// entry, wherever that entry is.
    #[test]
    fn checkpoint_checks_at_their_limits() {
        use crate::optimize::runner::testing::{assert_invalid, assert_valid, temp_dir};
        use serde_json::{json, Value};
        let dir = temp_dir("cmaes-limits");
        // 40 generations into the second run: the penalty history is full.
        let original = cmaes_checkpoint(&dir, RestartRegime::Ipop, 40);
        let lambda = original["optimizer"]["strategy"]["params"]["lambda"].as_u64().unwrap();
        let cap = (20.0 + 3.0 * 4.0 / lambda as f64).ceil() as usize;
        let history = original["optimizer"]["strategy"]["penalty"]["dfithist"].as_array().unwrap().len();
        assert_eq!(history, cap, "λ = {lambda}");
        let accepted = |edit: &dyn Fn(&mut Value)| {
            assert_valid::<Cmaes>(&original, &dir, |j| edit(&mut j["optimizer"]));
        };
        let check = |field: &str, edit: &dyn Fn(&mut Value)| {
            assert_invalid::<Cmaes>(&original, &dir, field, |j| edit(&mut j["optimizer"]));
        };
        let float = |x: f64| json!(format!("{x:?}"));
        accepted(&|_| {});

        check("optimizer.strategy.penalty.dfithist", &|o| {
            let h = o["strategy"]["penalty"]["dfithist"].as_array_mut().unwrap();
            h.push(h[0].clone());
        });
        check("optimizer.strategy.penalty.dfithist[3]", &|o| o["strategy"]["penalty"]["dfithist"][3] = json!("NaN"));
        check("optimizer.strategy.penalty.dfithist[3]", &|o| o["strategy"]["penalty"]["dfithist"][3] = json!("-1e-300"));
        check("optimizer.strategy.penalty.weights[1]", &|o| o["strategy"]["penalty"]["weights"][1] = json!("NaN"));
        check("optimizer.strategy.penalty.weights[1]", &|o| o["strategy"]["penalty"]["weights"][1] = json!("-0.5"));

        let scaled_weight = |o: &mut Value, factor: f64| {
            let w: f64 = o["strategy"]["params"]["weights"][0].as_str().unwrap().parse().unwrap();
            o["strategy"]["params"]["weights"][0] = float(w * factor);
        };
        accepted(&|o| scaled_weight(o, 1.0 + 5e-10));
        check("optimizer.strategy.params.weights[0]", &|o| scaled_weight(o, 1.0 + 2e-9));

        // B = I, D² = diag C, and c[0] set apart from D₀²: with C's largest
        // entry 1, an error of 1e-8 in c[0] is within 1e-6 of it; with every
        // entry 1e-4, it is not.
        let diagonal = |o: &mut Value, diag: [f64; 4], c0: f64| {
            let mut c = vec![float(0.0); 16];
            let mut b = c.clone();
            for i in 0..4 {
                c[5 * i] = float(diag[i]);
                b[5 * i] = float(1.0);
            }
            c[0] = float(c0);
            o["strategy"]["c"] = json!(c);
            o["strategy"]["b"] = json!(b);
            o["strategy"]["d"] = json!(diag.iter().map(|v| float(v.sqrt())).collect::<Vec<_>>());
        };
        accepted(&|o| diagonal(o, [1e-4, 1e-4, 1e-4, 1.0], 1e-4));
        accepted(&|o| diagonal(o, [1e-4, 1e-4, 1e-4, 1.0], 1e-4 + 1e-8));
        accepted(&|o| diagonal(o, [1e-4; 4], 1e-4 + 1e-11));
        check("optimizer.strategy.c[0]", &|o| diagonal(o, [1e-4; 4], 1e-4 + 1e-8));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A checkpoint's restart records: a finished optimiser's last run as it
    /// ended, the large runs against `max_restarts` on either side of its
    /// limit (the run under way counted, a small one not), and no small run
    /// first.
    #[test]
    fn restart_records_of_a_checkpoint_are_checked() {
        use crate::optimize::runner::testing::{assert_invalid, assert_valid, load, temp_dir};
        use serde_json::{json, Value};
        let dir = temp_dir("cmaes-runs");
        let accepted = |original: &Value, edit: &dyn Fn(&mut Value)| {
            assert_valid::<Cmaes>(original, &dir, |j| edit(&mut j["optimizer"]));
        };
        let check = |original: &Value, field: &str, edit: &dyn Fn(&mut Value)| {
            assert_invalid::<Cmaes>(original, &dir, field, |j| edit(&mut j["optimizer"]));
        };
        let max_restarts = |m: u32| move |o: &mut Value| o["config"]["max_restarts"] = json!(m);
        let plus_one = |key: &'static str| move |o: &mut Value| o[key] = json!(o[key].as_u64().unwrap() + 1);

        // Finished after two large runs, with max_restarts = 1.
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(4, -5.12, 5.12).unwrap()).unwrap();
        c.tol_fun = 1e-4;
        c.max_restarts = 1;
        let path = dir.join("finished.json");
        Runner::new(Cmaes::new(c, 3).unwrap())
            .with_direction(Direction::Minimize)
            .with_checkpoint(&path)
            .run(|x: &[f64]| Some(rastrigin(x)))
            .unwrap();
        let finished = load(&path);
        assert!(finished["optimizer"]["finished"].is_string(), "{}", finished["optimizer"]["finished"]);
        assert_eq!(finished["optimizer"]["runs"].as_array().unwrap().len(), 2);
        accepted(&finished, &|_| {});
        check(&finished, "optimizer.runs: 2 large-population runs ended,", &max_restarts(0));
        check(&finished, "optimizer.run_start, generation", &plus_one("run_start"));
        check(&finished, "optimizer.run_start, generation", &plus_one("generation"));

        // Under way: one large run ended, the second running, which
        // max_restarts = 0 would not have started.
        let ipop = cmaes_checkpoint(&dir, RestartRegime::Ipop, 5);
        accepted(&ipop, &max_restarts(1));
        check(&ipop, "optimizer.runs: 1 large-population runs ended and another under way,", &max_restarts(0));

        // BIPOP, a small run after the first large one: allowed with
        // max_restarts = 0 (small runs do not count); never first.
        let bipop = cmaes_checkpoint(&dir, RestartRegime::Bipop, 5);
        assert!(bipop["optimizer"]["small"].as_bool().unwrap());
        accepted(&bipop, &max_restarts(0));
        check(&bipop, "optimizer.runs[0].small", &|o| o["runs"][0]["small"] = json!(true));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The history lengths are `cmaes.m`'s, worked out by hand: TolFun's
    /// 10 + ⌈30n/λ⌉, stagnation's 120 + ⌈30n/λ⌉ growing as ⌈0.2·g⌉ up to
    /// 20 000, the penalty's ⌈20 + 3n/λ⌉.
    #[test]
    fn history_lengths_are_cmaes_ms() {
        let strategy = |n: usize, lambda: usize| {
            let mut config = CmaesConfig::new(vec![0.0; n], vec![1.0; n]);
            config.population_size = Some(lambda);
            Cmaes::new(config, 1).unwrap().strategy
        };
        // n = 3, λ = 7: 30n/λ = 12.86, 3n/λ = 1.29.
        let s = strategy(3, 7);
        assert_eq!((s.fun_hist_len(), s.stagnation_min_len(), s.dfithist_cap()), (23, 133, 22));
        assert_eq!(s.stagnation_window(0), 133);
        assert_eq!(s.stagnation_window(665), 133);
        assert_eq!(s.stagnation_window(666), 134);
        assert_eq!(s.stagnation_window(1000), 200);
        assert_eq!(s.stagnation_window(100_001), 20_000);
        // n = 5, λ = 15: whole numbers (30n/λ = 10, 3n/λ = 1).
        let s = strategy(5, 15);
        assert_eq!((s.fun_hist_len(), s.stagnation_min_len(), s.dfithist_cap()), (20, 130, 21));
        // n = 10, λ = 4: 30n/λ = 75, 3n/λ = 7.5.
        let s = strategy(10, 4);
        assert_eq!((s.fun_hist_len(), s.stagnation_min_len(), s.dfithist_cap()), (85, 195, 28));
    }

    /// A checkpoint of another optimiser type is a `Json` error, one of a
    /// 4-dimensional search is recognised by its identity.
    #[test]
    fn checkpoints_of_other_runs_are_told_apart() {
        use crate::optimize::runner::testing::temp_dir;
        use crate::optimize::{GaConfig, GeneticAlgorithm, OptimizeError};
        let dir = temp_dir("cmaes-other");
        let path = dir.join("ga.json");
        let mut config = GaConfig::thesis(4);
        config.max_generations = 3;
        config.population_size = 10;
        Runner::new(GeneticAlgorithm::new(config, 1).unwrap())
            .with_checkpoint(&path)
            .run(|x: &[f64]| Some(-sphere(x)))
            .unwrap();
        let err = Runner::<Cmaes>::resume(&path).err().unwrap();
        assert!(matches!(err, OptimizeError::Json { .. }), "{err}");

        let identity = |names: &[&str]| serde_json::json!({"method": "cmaes", "controls": names, "seed": 3});
        let path = dir.join("cmaes.json");
        let c = CmaesConfig::new(vec![0.5; 4], vec![0.1; 4]);
        Runner::new(Cmaes::new(c, 3).unwrap())
            .with_identity(identity(&["a", "b", "c", "d"]))
            .with_checkpoint(&path)
            .with_max_generations(3)
            .run(|x: &[f64]| Some(-sphere(x)))
            .unwrap();
        let err = Runner::<Cmaes>::resume_checked(&path, &identity(&["a", "b", "c", "d", "e", "f", "g"])).err().unwrap();
        let OptimizeError::Mismatch { differences, .. } = &err else { panic!("{err}") };
        assert_eq!(
            differences,
            &vec![r#"controls: the checkpoint has ["a","b","c","d"], this run ["a","b","c","d","e","f","g"]"#.to_string()]
        );
        assert!(Runner::<Cmaes>::resume_checked(&path, &identity(&["a", "b", "c", "d"])).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn random_edits_of_a_checkpoint_never_panic() {
        use crate::optimize::runner::testing::{fuzz, temp_dir};
        let dir = temp_dir("cmaes-fuzz");
        let ipop = cmaes_checkpoint(&dir, RestartRegime::Ipop, 5);
        fuzz::<Cmaes>(&ipop, &dir, 200, 3);
        let bipop = cmaes_checkpoint(&dir, RestartRegime::Bipop, 5);
        assert!(bipop["optimizer"]["small"].as_bool().unwrap());
        fuzz::<Cmaes>(&bipop, &dir, 200, 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// λ never grows past MAX_POPULATION: the restart that would pass it
    /// finishes the optimiser instead.
    #[test]
    fn restarts_stop_at_the_population_cap() {
        let mut c = CmaesConfig::new(vec![1.0; 2], vec![0.5; 2]);
        c.population_size = Some(crate::optimize::MAX_POPULATION / 2 + 1);
        c.max_restarts = 5;
        c.tol_fun = 1e300;
        let mut runner = Runner::new(Cmaes::new(c, 0).unwrap()).with_direction(Direction::Minimize);
        let report = runner.run(|x: &[f64]| Some(sphere(x))).unwrap();
        let StopReason::Finished(reason) = report.stop_reason else { panic!("{:?}", report.stop_reason) };
        assert!(reason.contains("would exceed the cap"), "{reason}");
        assert_eq!(runner.optimizer().runs().len(), 1);
    }

    #[test]
    fn resume_after_kill_matches_uninterrupted_run() {
        let dir = std::env::temp_dir().join(format!("gsim-cmaes-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let full = small_run(7);
        let full_json = serde_json::to_string(&full).unwrap();
        let objective = |x: &[f64]| (x[2] < 4.0).then(|| rastrigin(x));
        // Kill points: early, and just after the first restart.
        let mut c = CmaesConfig::in_bounds(Bounds::uniform(5, -5.12, 5.12).unwrap()).unwrap();
        c.tol_fun = 1e-4;
        c.max_restarts = 2;
        let mut probe = Runner::new(Cmaes::new(c.clone(), 7).unwrap())
            .with_direction(Direction::Minimize)
            .with_max_evaluations(20_000);
        probe.run(objective).unwrap();
        let first_restart = probe.optimizer().runs()[0].end_generation;
        for k in [1, 13, first_restart, first_restart + 1] {
            let path = dir.join(format!("cma-{k}.json"));
            let flag = std::sync::Arc::new(AtomicBool::new(false));
            let f2 = flag.clone();
            let stopped = Runner::new(Cmaes::new(c.clone(), 7).unwrap())
                .with_direction(Direction::Minimize)
                .with_max_evaluations(20_000)
                .with_checkpoint(&path)
                .with_interrupt(flag)
                .with_progress(move |p| {
                    if p.generation == k {
                        f2.store(true, Ordering::SeqCst);
                    }
                })
                .run(objective)
                .unwrap();
            assert_eq!(stopped.stop_reason, StopReason::Interrupted);
            assert_eq!(stopped.generations, k);
            let mut resumed = Runner::<Cmaes>::resume(&path).unwrap();
            let report = resumed.run(objective).unwrap();
            assert_eq!(
                serde_json::to_string(&report).unwrap(),
                full_json,
                "resumed after {k}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Hansen's tutorial (arXiv:1604.00772), Table 1 and Fig. 6's
    /// (μ/μ_w, λ)-CMA-ES with positive weights, written again from the
    /// paper: C^{-1/2} from nalgebra's eigensolver rather than the crate's
    /// Jacobi, the rank-one and rank-μ updates as matrix products, `c1`'s
    /// correction folded into `c1a` (pycma's form). Only `cmaes.m`'s cap of
    /// the step-size change at e and its flat-fitness rule are added.
    struct Tutorial {
        lambda: usize,
        weights: Vec<f64>,
        mueff: f64,
        cc: f64,
        cs: f64,
        c1: f64,
        cmu: f64,
        damps: f64,
        chin: f64,
        mean: nalgebra::DVector<f64>,
        sigma: f64,
        c: nalgebra::DMatrix<f64>,
        pc: nalgebra::DVector<f64>,
        ps: nalgebra::DVector<f64>,
        g: i32,
        /// Generations whose h_σ was 0 (the evolution path too long).
        stalled: usize,
        /// The first generation's normalised |p_σ|/χ_n over h_σ's
        /// threshold, and h_σ.
        first: (f64, bool),
    }

    impl Tutorial {
        fn new(mean: &[f64], sigma: &[f64], lambda: usize) -> Self {
            let n = mean.len() as f64;
            let mu = lambda / 2;
            let w: Vec<f64> = (1..=mu).map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln()).collect();
            let total: f64 = w.iter().sum();
            let weights: Vec<f64> = w.iter().map(|v| v / total).collect();
            let mueff = weights.iter().sum::<f64>().powi(2) / weights.iter().map(|v| v * v).sum::<f64>();
            let cs = (mueff + 2.0) / (n + mueff + 5.0);
            let c1 = 2.0 / ((n + 1.3).powi(2) + mueff);
            let sigma0 = sigma.iter().copied().fold(0.0, f64::max);
            Tutorial {
                lambda,
                weights,
                mueff,
                cc: (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n),
                cs,
                c1,
                cmu: (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0).powi(2) + mueff)),
                damps: 1.0 + 2.0 * (0.0f64).max(((mueff - 1.0) / (n + 1.0)).sqrt() - 1.0) + cs,
                chin: n.sqrt() * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n)),
                mean: nalgebra::DVector::from_column_slice(mean),
                sigma: sigma0,
                c: nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    mean.len(),
                    sigma.iter().map(|s| (s / sigma0).powi(2)),
                )),
                pc: nalgebra::DVector::zeros(mean.len()),
                ps: nalgebra::DVector::zeros(mean.len()),
                g: 0,
                stalled: 0,
                first: (0.0, false),
            }
        }

        /// One generation from the candidates and their costs (minimised).
        fn tell(&mut self, xs: &[Vec<f64>], costs: &[f64]) {
            use nalgebra::{DMatrix, DVector};
            let n = self.mean.len();
            let mut order: Vec<usize> = (0..self.lambda).collect();
            order.sort_by(|&a, &b| costs[a].partial_cmp(&costs[b]).unwrap());
            let x = |k: usize| DVector::from_column_slice(&xs[order[k]]);
            let old = self.mean.clone();
            self.mean = (0..self.weights.len()).map(|k| x(k) * self.weights[k]).sum();
            let y = (&self.mean - &old) / self.sigma;
            let eig = self.c.clone().symmetric_eigen();
            let inv_sqrt = &eig.eigenvectors
                * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| 1.0 / v.sqrt()))
                * eig.eigenvectors.transpose();
            self.ps = &self.ps * (1.0 - self.cs) + inv_sqrt * &y * (self.cs * (2.0 - self.cs) * self.mueff).sqrt();
            self.g += 1;
            let hsig = self.ps.norm() / (1.0 - (1.0 - self.cs).powi(2 * self.g)).sqrt() / self.chin
                < 1.4 + 2.0 / (n as f64 + 1.0);
            self.stalled += usize::from(!hsig);
            if self.g == 1 {
                let threshold = 1.4 + 2.0 / (n as f64 + 1.0);
                self.first = (self.ps.norm() / (1.0 - (1.0 - self.cs).powi(2)).sqrt() / self.chin / threshold, hsig);
            }
            let hsig = if hsig { 1.0 } else { 0.0 };
            self.pc = &self.pc * (1.0 - self.cc) + &y * (hsig * (self.cc * (2.0 - self.cc) * self.mueff).sqrt());
            let c1a = self.c1 - (1.0 - hsig) * self.c1 * self.cc * (2.0 - self.cc);
            let mut rank_mu = DMatrix::zeros(n, n);
            for (k, w) in self.weights.iter().enumerate() {
                let yk = (x(k) - &old) / self.sigma;
                rank_mu += &yk * yk.transpose() * *w;
            }
            self.c = &self.c * (1.0 - c1a - self.cmu) + &self.pc * self.pc.transpose() * self.c1 + rank_mu * self.cmu;
            self.sigma *= ((self.cs / self.damps) * (self.ps.norm() / self.chin - 1.0)).min(1.0).exp();
            let kth = ((0.1 + self.lambda as f64 / 4.0).ceil() as usize).min(self.lambda - 1);
            if costs[order[0]] == costs[order[kth]] {
                self.sigma *= (0.2 + self.cs / self.damps).exp();
            }
        }
    }

    /// Generation after generation, the strategy's mean, step size, paths
    /// and covariance are the tutorial's (to rounding), from an anisotropic
    /// start, on a rotated ellipsoid, on a terraced sphere whose ties
    /// and flat generations exercise the ranking and the flat-fitness rule,
    /// and on a linear slope, where the evolution path grows long enough
    /// that h_σ stops the rank-one update in some generations and not in
    /// others.
    #[test]
    fn each_generation_is_the_tutorials_update() {
        fn rotated_ellipsoid(x: &[f64]) -> f64 {
            // y = R x with R mixing every pair of coordinates.
            let n = x.len();
            (0..n)
                .map(|i| {
                    let y: f64 = (0..n).map(|j| ((i + 2 * j) as f64).cos() * x[j]).sum();
                    10f64.powf(3.0 * i as f64 / (n - 1) as f64) * y * y
                })
                .sum()
        }
        fn terraced(x: &[f64]) -> f64 {
            (4.0 * sphere(x)).floor()
        }
        fn slope(x: &[f64]) -> f64 {
            x.iter().enumerate().map(|(i, v)| (i + 1) as f64 * v).sum()
        }
        // Runs both for `generations` from `seed`, comparing every
        // generation; returns the tutorial and the number of flat ones.
        let follow = |f: fn(&[f64]) -> f64, generations: usize, seed: u64, population_size: Option<usize>| {
            let mean = [1.0, -2.0, 0.5, 3.0, -1.0];
            let sigma = [0.5, 1.0, 0.25, 0.8, 0.6];
            let mut config = CmaesConfig::new(mean.to_vec(), sigma.to_vec());
            config.max_restarts = 0;
            config.population_size = population_size;
            let mut cm = Cmaes::new(config, seed).unwrap();
            let mut tut = Tutorial::new(&mean, &sigma, cm.parameters().lambda);
            let mut flat = 0;
            for g in 0..generations {
                let xs = cm.ask();
                let costs: Vec<f64> = xs.iter().map(|x| f(x)).collect();
                let scores: Vec<f64> = costs.iter().map(|c| -c).collect();
                let mut sorted = costs.clone();
                sorted.sort_by(f64::total_cmp);
                flat += usize::from(sorted[0] == sorted[(0.1 + xs.len() as f64 / 4.0).ceil() as usize]);
                tut.tell(&xs, &costs);
                cm.tell(&xs, &scores);
                assert!(cm.finished().is_none() && cm.runs().is_empty(), "seed {seed}, generation {g}: the run ended");
                let st = &cm.strategy;
                let close = |what: &str, a: &[f64], b: &[f64]| {
                    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    for (i, (x, y)) in a.iter().zip(b).enumerate() {
                        assert!((x - y).abs() <= 1e-9 * scale, "seed {seed}, generation {g}: {what}[{i}] {x} against {y}");
                    }
                };
                close("mean", &st.mean, tut.mean.as_slice());
                close("sigma", &[st.sigma], &[tut.sigma]);
                close("ps", &st.ps, tut.ps.as_slice());
                close("pc", &st.pc, tut.pc.as_slice());
                close("C", &st.c, tut.c.transpose().as_slice());
            }
            (tut, flat)
        };
        follow(rotated_ellipsoid, 150, 11, None);
        let (_, flat) = follow(terraced, 40, 11, None);
        assert!(flat > 0, "no flat generation: the rule went untested");
        let (tut, _) = follow(slope, 40, 11, None);
        assert!(tut.stalled > 0 && tut.stalled < 40, "h_σ was 0 in {} of 40 generations", tut.stalled);
        // h_σ's normaliser √(1 − (1 − c_σ)^(2g)) matters in the first
        // generations: on the slope from many seeds, with λ = 24 (whose
        // larger selected mean step brings |p_σ| near the threshold), the
        // first generation's h_σ must come out both ways, its
        // near-threshold cases included.
        let first: Vec<(f64, bool)> = (0..24).map(|seed| follow(slope, 1, seed, Some(24)).0.first).collect();
        assert!(first.iter().any(|f| f.1) && first.iter().any(|f| !f.1), "first generations' h_σ {first:?}");
        assert!(first.iter().any(|f| !f.1 && f.0 < 1.1), "no first generation's normalised |p_σ|/χ_n just over the threshold: {first:?}");
    }

    /// `cmaes.m`'s "handle boundaries" block (version 3.61, default
    /// `flgscale = 0`), written again from its source beside [`Tutorial`]:
    /// `myprctile`, the IQR-based `dfithist`, the initial weights scaled by
    /// `diag C / mean(diag C)`, their increase while the mean is out of
    /// bounds and moving away, and the penalty added to the raw costs.
    struct BoundaryHandling {
        lower: Vec<f64>,
        upper: Vec<f64>,
        weights: Vec<f64>,
        dfithist: Vec<f64>,
        validfitval: bool,
        iniphase: bool,
    }

    impl BoundaryHandling {
        fn new(lower: &[f64], upper: &[f64]) -> Self {
            BoundaryHandling {
                lower: lower.to_vec(),
                upper: upper.to_vec(),
                weights: vec![0.0; lower.len()],
                dfithist: vec![1.0],
                validfitval: false,
                iniphase: true,
            }
        }

        /// `myprctile(inar, perc)` for one percentile.
        fn myprctile(inar: &[f64], p: f64) -> f64 {
            let mut sar = inar.to_vec();
            sar.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let n = sar.len() as f64;
            if p <= 100.0 * (0.5 / n) {
                return sar[0];
            }
            if p >= 100.0 * ((n - 0.5) / n) {
                return sar[sar.len() - 1];
            }
            // 1-based as in the source: the largest i with p > 100 (i − 0.5) / N.
            let avail = |i: usize| 100.0 * (i as f64 - 0.5) / n;
            let i = (1..=sar.len()).filter(|&i| p > avail(i)).max().unwrap();
            sar[i - 1] + (sar[i] - sar[i - 1]) * (p - avail(i)) / (avail(i + 1) - avail(i))
        }

        /// `fitness.sel` of one generation; `countiter` counts this one.
        #[allow(clippy::too_many_arguments)]
        fn sel(
            &mut self,
            tut: &Tutorial,
            xold: &[f64],
            countiter: i32,
            arx: &[Vec<f64>],
            arxvalid: &[Vec<f64>],
            raw: &[f64],
        ) -> Vec<f64> {
            let n = self.weights.len();
            let nf = n as f64;
            let diag_c: Vec<f64> = (0..n).map(|i| tut.c[(i, i)]).collect();
            let mean_diag = diag_c.iter().sum::<f64>() / nf;
            let mut val = (Self::myprctile(raw, 75.0) - Self::myprctile(raw, 25.0))
                / nf
                / mean_diag
                / tut.sigma.powi(2);
            if !val.is_finite() {
                val = self.dfithist.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            } else if val == 0.0 {
                val = self.dfithist.iter().copied().filter(|&v| v > 0.0).fold(f64::INFINITY, f64::min);
            } else if !self.validfitval {
                self.dfithist.clear();
                self.validfitval = true;
            }
            if (self.dfithist.len() as f64) < 20.0 + (3.0 * nf) / tut.lambda as f64 {
                self.dfithist.push(val);
            } else {
                self.dfithist.remove(0);
                self.dfithist.push(val);
            }
            let xmean = tut.mean.as_slice();
            let mut tx = xmean.to_vec();
            let mut ti = vec![0.0; n];
            for i in 0..n {
                if tx[i] < self.lower[i] {
                    tx[i] = self.lower[i];
                    ti[i] = -1.0;
                }
                if tx[i] > self.upper[i] {
                    tx[i] = self.upper[i];
                    ti[i] = 1.0;
                }
            }
            let any_ti = ti.iter().any(|&t| t != 0.0);
            if self.iniphase && any_ti {
                let mut sorted = self.dfithist.clone();
                sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
                let m = sorted.len();
                let median = if m % 2 == 1 { sorted[m / 2] } else { 0.5 * (sorted[m / 2 - 1] + sorted[m / 2]) };
                for i in 0..n {
                    if self.lower[i] > f64::NEG_INFINITY || self.upper[i] < f64::INFINITY {
                        self.weights[i] = 2.0002 * median / (diag_c[i] / mean_diag);
                    }
                }
                if self.validfitval && countiter > 2 {
                    self.iniphase = false;
                }
            }
            if any_ti {
                let sign = |v: f64| if v > 0.0 { 1.0 } else if v < 0.0 { -1.0 } else { 0.0 };
                for i in 0..n {
                    let d = xmean[i] - tx[i];
                    let far = d.abs() > 3.0 * (1.0f64).max(nf.sqrt() / tut.mueff) * tut.sigma * diag_c[i].sqrt();
                    if ti[i] != 0.0 && far && sign(d) == sign(xmean[i] - xold[i]) {
                        self.weights[i] *= 1.2f64.powf((tut.mueff / 10.0 / nf).min(1.0));
                    }
                }
            }
            (0..raw.len())
                .map(|k| raw[k] + (0..n).map(|i| self.weights[i] * (arxvalid[k][i] - arx[k][i]).powi(2)).sum::<f64>())
                .collect()
        }
    }

    /// With bounds, each generation is the tutorial's update of the samples
    /// ranked by `cmaes.m`'s penalised costs: bounds above, below, on both
    /// sides and none, an optimum far outside them so that the mean leaves
    /// the box, the penalty's weights and history compared with the strategy.
    /// Then, on hand-set states, the cases a run rarely reaches: the mean far
    /// out and moving away (the weights grow), moving back, near the bound,
    /// standing still; the initial phase; flat and failed generations.
    #[test]
    fn bounded_generations_are_cmaes_ms_boundary_handling() {
        let lower = [f64::NEG_INFINITY, -1.0, -0.2, f64::NEG_INFINITY, -3.0];
        let upper = [1.0, f64::INFINITY, 0.2, f64::INFINITY, 3.0];
        let centre = [100.0, -100.0, 5.0, 0.5, -0.5];
        let cost = |x: &[f64]| -> f64 {
            (0..5)
                .map(|i| {
                    let y: f64 = (0..5).map(|j| ((i + 2 * j) as f64).cos() * (x[j] - centre[j])).sum();
                    10f64.powf(i as f64 / 2.0) * y * y
                })
                .sum()
        };
        let mean = [0.8, -0.8, 0.0, 0.0, 1.0];
        let sigma = [0.4, 0.5, 0.1, 0.6, 0.8];
        let close = |what: &str, a: &[f64], b: &[f64]| {
            assert_eq!(a.len(), b.len(), "{what}: lengths");
            let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert!((x - y).abs() <= 1e-9 * scale, "{what}[{i}]: {x} against {y}");
            }
        };
        // λ = 15 makes the history's cap 20 + 3n/λ a whole number (21).
        let trajectory = |population: Option<usize>| -> Cmaes {
            let mut config = CmaesConfig::new(mean.to_vec(), sigma.to_vec());
            config.bounds = Some(Bounds::new(lower.to_vec(), upper.to_vec()).unwrap());
            config.max_restarts = 0;
            config.population_size = population;
            let mut cm = Cmaes::new(config, 5).unwrap();
            let mut tut = Tutorial::new(&mean, &sigma, cm.parameters().lambda);
            let mut bnd = BoundaryHandling::new(&lower, &upper);
            let mut xold = mean.to_vec();
            let mut outside = 0;
            for g in 0..150 {
                let samples = cm.sample();
                let xs = cm.ask();
                let arx: Vec<Vec<f64>> = samples.iter().map(|s| s.x.clone()).collect();
                let raw: Vec<f64> = xs.iter().map(|x| cost(x)).collect();
                let sel = bnd.sel(&tut, &xold, g + 1, &arx, &xs, &raw);
                outside += usize::from((0..5).any(|i| tut.mean[i] < lower[i] || tut.mean[i] > upper[i]));
                xold = tut.mean.as_slice().to_vec();
                tut.tell(&arx, &sel);
                cm.tell(&xs, &raw.iter().map(|c| -c).collect::<Vec<_>>());
                assert!(cm.finished().is_none() && cm.runs().is_empty(), "generation {g}: the run ended");
                let st = &cm.strategy;
                let at = |what: &str| format!("λ = {}, generation {g}: {what}", st.params.lambda);
                close(&at("penalty weights"), &st.penalty.weights, &bnd.weights);
                close(&at("dfithist"), &st.penalty.dfithist, &bnd.dfithist);
                assert_eq!(st.penalty.initial_phase, bnd.iniphase, "{}", at("initial phase"));
                close(&at("mean"), &st.mean, tut.mean.as_slice());
                close(&at("sigma"), &[st.sigma], &[tut.sigma]);
                close(&at("C"), &st.c, tut.c.transpose().as_slice());
            }
            assert!(outside > 10, "the mean was outside the bounds in {outside} generations only");
            assert!(!bnd.iniphase, "the initial phase never ended");
            cm
        };
        trajectory(Some(15));
        // λ = 4 puts √n/μ_eff above 1 in the distance's factor.
        for cm in [trajectory(Some(4)), trajectory(None)] {
            // Hand-set states, each penalised by both from the same start.
            let bounds = cm.config.bounds.clone().unwrap();
            let n = 5;
            let st0 = cm.strategy.clone();
            let mueff = st0.params.mueff;
            // The distance beyond which the weights grow, per coordinate.
            let far = |i: usize| 3.0 * (1.0f64).max((n as f64).sqrt() / mueff) * st0.sigma * st0.c[i * n + i].sqrt();
            type Edit<'a> = Box<dyn Fn(&mut Strategy) + 'a>;
            let out = |i: usize, times: f64, moving: f64| -> Edit<'_> {
                Box::new(move |st: &mut Strategy| {
                    let side = if upper[i].is_finite() { 1.0 } else { -1.0 };
                    let edge = if side > 0.0 { upper[i] } else { lower[i] };
                    st.mean[i] = edge + side * times * far(i);
                    st.prev_mean[i] = st.mean[i] - side * moving * far(i);
                })
            };
            // (what, edit, initial phase at this iteration, all costs equal to, the weight that grows)
            let cases: Vec<(&str, Edit<'_>, Option<u64>, Option<f64>, Option<usize>)> = vec![
                ("far above the upper bound, moving away", out(0, 2.0, 0.5), None, None, Some(0)),
                ("far above, moving back", out(0, 2.0, -0.5), None, None, None),
                ("far above, standing still", out(0, 2.0, 0.0), None, None, None),
                ("above, within the distance", out(0, 0.8, 0.5), None, None, None),
                ("far below the lower bound, moving away", out(1, 3.0, 1.0), None, None, Some(1)),
                ("far below, standing still", out(1, 3.0, 0.0), None, None, None),
                ("far out of a box bounded on both sides", out(4, 1.5, 0.2), None, None, Some(4)),
                ("the initial phase at generation 2", out(2, 0.1, 0.1), Some(1), None, None),
                ("the initial phase ending at generation 3", out(2, 0.1, 0.1), Some(2), None, None),
                ("a flat generation", out(0, 2.0, 0.5), None, Some(7.0), Some(0)),
                ("failures only", out(1, 3.0, 1.0), None, Some(f64::INFINITY), Some(1)),
            ];
            for (what, edit, initial, flat, grows) in cases {
                let mut c = cm.clone();
                edit(&mut c.strategy);
                if let Some(iteration) = initial {
                    c.strategy.penalty.initial_phase = true;
                    c.strategy.penalty.weights = vec![0.0; n];
                    c.strategy.iteration = iteration;
                }
                let st = c.strategy.clone();
                let samples = c.sample();
                let arx: Vec<Vec<f64>> = samples.iter().map(|s| s.x.clone()).collect();
                let arxvalid: Vec<Vec<f64>> = samples.iter().map(|s| s.feasible.clone()).collect();
                let raw: Vec<f64> = match flat {
                    Some(v) => vec![v; arx.len()],
                    None => arxvalid.iter().map(|x| cost(x)).collect(),
                };
                let mut tut = Tutorial::new(&st.mean, &sigma, st.params.lambda);
                tut.sigma = st.sigma;
                tut.c = nalgebra::DMatrix::from_row_slice(n, n, &st.c);
                let mut bnd = BoundaryHandling {
                    lower: lower.to_vec(),
                    upper: upper.to_vec(),
                    weights: st.penalty.weights.clone(),
                    dfithist: st.penalty.dfithist.clone(),
                    validfitval: st.penalty.valid,
                    iniphase: st.penalty.initial_phase,
                };
                let expected = bnd.sel(&tut, &st.prev_mean, st.iteration as i32 + 1, &arx, &arxvalid, &raw);
                let mut sel = raw.clone();
                c.strategy.penalize(&bounds, &samples, &raw, &mut sel);
                let pen = &c.strategy.penalty;
                let what = format!("λ = {}, {what}", st.params.lambda);
                close(&format!("{what}: weights"), &pen.weights, &bnd.weights);
                close(&format!("{what}: dfithist"), &pen.dfithist, &bnd.dfithist);
                assert_eq!(pen.initial_phase, bnd.iniphase, "{what}: initial phase");
                assert_eq!(pen.initial_phase, initial == Some(1), "{what}: initial phase");
                if flat == Some(f64::INFINITY) {
                    assert!(sel.iter().all(|v| *v == f64::INFINITY), "{what}: {sel:?}");
                } else {
                    close(&format!("{what}: penalised costs"), &sel, &expected);
                }
                // Independently of the transcription: which weights grew, by the factor.
                let factor = 1.2f64.powf((mueff / 10.0 / n as f64).min(1.0));
                for i in 0..n {
                    let (before, after) = (st0.penalty.weights[i], pen.weights[i]);
                    if initial.is_some() {
                        assert_eq!(after == 0.0, !bounds.is_bounded(i), "{what}: weight {i} = {after}");
                    } else if grows == Some(i) {
                        assert!((after - factor * before).abs() <= 1e-12 * after, "{what}: weight {i} {before} → {after}");
                    } else {
                        assert_eq!(after, before, "{what}: weight {i}");
                    }
                }
            }
        }
    }

    /// Each restart follows its regime's rule, from hand-set histories: a
    /// BIPOP small run when the small runs have used fewer evaluations, with
    /// λ_s = ⌊λ_def (λ_l / (2 λ_def))^(U²)⌋ and σ₀·10^(−2U) from the stream's
    /// U; a large run on a tie, λ doubled; the run count against
    /// `max_restarts` at its edge; the restart mean uniform in the bounds
    /// where both are finite and the configured mean elsewhere.
    #[test]
    fn each_restart_follows_its_regimes_rule() {
        let bounds = Bounds::new(vec![-2.0, 0.0, f64::NEG_INFINITY], vec![3.0, f64::INFINITY, 1.0]).unwrap();
        let mut config = CmaesConfig::new(vec![0.5, 1.5, -0.5], vec![0.2, 0.4, 0.1]);
        config.bounds = Some(bounds);
        config.restart_regime = RestartRegime::Bipop;
        config.max_restarts = 3;
        let base = Cmaes::new(config.clone(), 9).unwrap();
        let default = base.parameters().lambda;
        let run = |start: u64, end: u64, population_size: usize, small: bool| RunSummary {
            start_generation: start,
            end_generation: end,
            population_size,
            reason: "tolfun".into(),
            small,
        };
        let after = |runs: Vec<RunSummary>, config: &CmaesConfig| {
            let mut cm = Cmaes::new(config.clone(), 9).unwrap();
            cm.generation = runs.last().unwrap().end_generation;
            cm.runs = runs;
            cm.restart("tolfun");
            cm
        };
        // The restart mean: one uniform draw per coordinate from the
        // restart stream, used where both bounds are finite.
        let expected_mean = |cm: &Cmaes| {
            let mut rng = stream(9, cm.generation, PURPOSE_RESTART, cm.runs.len() as u64);
            let u: Vec<f64> = (0..3).map(|_| rng.random::<f64>()).collect();
            vec![-2.0 + 5.0 * u[0], 1.5, -0.5]
        };

        // Four large runs (λ up to 8·λ_def), no small one yet: small runs, for
        // several draws of U.
        let mut larger = 0;
        for end in 200..212 {
            let history = vec![
                run(0, 100, default, false),
                run(100, 150, 2 * default, false),
                run(150, 175, 4 * default, false),
                run(175, end, 8 * default, false),
            ];
            let cm = after(history, &config);
            let u = stream(9, end, PURPOSE_BIPOP, 4).random::<f64>();
            let lambda = ((default as f64 * 4f64.powf(u * u)).floor() as usize).max(default);
            larger += usize::from(lambda > default);
            assert!(cm.small && cm.finished.is_none(), "generation {end}");
            assert_eq!(cm.strategy.params.lambda, lambda, "generation {end}: U = {u}");
            let sigma0 = 0.4 * 10f64.powf(-2.0 * u);
            assert!((cm.strategy.sigma0 - sigma0).abs() <= 1e-15 * sigma0, "generation {end}: σ₀ {} against {sigma0}", cm.strategy.sigma0);
            assert_eq!(cm.strategy.sigma, cm.strategy.sigma0);
            assert_eq!(cm.run_start, end);
            assert_eq!(cm.strategy.mean, expected_mean(&cm), "generation {end}");
        }
        assert!(larger >= 3, "only {larger} draws gave a small run above λ_def");

        // Small runs used as many evaluations as the large ones: a large run.
        let cm = after(vec![run(0, 100, default, false), run(100, 200, default, true)], &config);
        assert!(!cm.small && cm.finished.is_none());
        assert_eq!(cm.strategy.params.lambda, 2 * default);
        assert_eq!(cm.strategy.sigma0, 0.4);
        assert_eq!(cm.strategy.mean, expected_mean(&cm));

        // IPOP: three large runs ended, three restarts allowed: a fourth run;
        // after the fourth, finished.
        let mut ipop = config.clone();
        ipop.restart_regime = RestartRegime::Ipop;
        ipop.restart_mean = RestartMean::Initial;
        let three: Vec<RunSummary> = (0..3).map(|k| run(10 * k, 10 * k + 10, default << k, false)).collect();
        let cm = after(three.clone(), &ipop);
        assert!(cm.finished.is_none());
        assert_eq!(cm.strategy.params.lambda, 8 * default);
        assert_eq!(cm.strategy.mean, vec![0.5, 1.5, -0.5], "RestartMean::Initial");
        let mut four = three;
        four.push(run(30, 40, 8 * default, false));
        let cm = after(four, &ipop);
        assert_eq!(cm.finished.as_deref(), Some(format!("tolfun (run 4 of 4, λ = {})", 8 * default).as_str()));
        // Small runs do not count: BIPOP with the same four large runs and
        // more small evaluations than large ones finishes too, and with
        // three large ones goes on.
        let mut many_small: Vec<RunSummary> = (0..3).map(|k| run(10 * k, 10 * k + 10, default << k, false)).collect();
        many_small.push(run(30, 1000, default, true));
        let cm = after(many_small, &config);
        assert!(cm.finished.is_none() && !cm.small);
        assert_eq!(cm.strategy.params.lambda, 8 * default);

        // The population cap: the next λ may reach it, not exceed it.
        let cap = crate::optimize::MAX_POPULATION;
        let mut capped = ipop.clone();
        capped.population_size = Some(cap / 2);
        let cm = after(vec![run(0, 10, cap / 2, false)], &capped);
        assert!(cm.finished.is_none(), "{:?}", cm.finished);
        assert_eq!(cm.strategy.params.lambda, cap);
        let cm = after(vec![run(0, 10, cap / 2, false), run(10, 20, cap, false)], &capped);
        assert!(cm.finished.as_deref().unwrap().contains("would exceed the cap"), "{:?}", cm.finished);
    }

    /// Each termination criterion fires at its definition's threshold and
    /// not before, on a hand-set state where nothing else would fire.
    #[test]
    fn each_termination_criterion_fires_where_its_definition_says() {
        let mut config = CmaesConfig::new(vec![1.0, 2.0, 3.0], vec![1.0; 3]);
        config.tol_x = 2f64.powi(-20);
        config.tol_fun = 2f64.powi(-10);
        config.tol_condition = 1e4;
        config.tol_up_sigma = 10.0;
        let base = Cmaes::new(config, 0).unwrap();
        let lambda = base.parameters().lambda;
        let raw: Vec<f64> = (0..lambda).map(|k| 5.0 + k as f64).collect();
        let ones = [1.0; 3];
        let reason = |edit: &dyn Fn(&mut Strategy), raw: &[f64], ev: Option<&[f64]>| {
            let mut cm = base.clone();
            edit(&mut cm.strategy);
            cm.termination(raw, ev)
        };
        let none: &dyn Fn(&mut Strategy) = &|_| {};
        assert_eq!(reason(none, &raw, Some(&ones)), None);

        // Numerical trouble.
        assert_eq!(
            reason(none, &raw, None).as_deref(),
            Some("numerical: covariance matrix not positive definite")
        );
        let broken: [&dyn Fn(&mut Strategy); 6] = [
            &|s| s.sigma = f64::NAN,
            &|s| s.sigma = 0.0,
            &|s| s.sigma = -1.0,
            &|s| s.mean[1] = f64::INFINITY,
            &|s| s.c[4] = f64::NAN,
            &|s| s.pc[2] = f64::NEG_INFINITY,
        ];
        for edit in broken {
            assert_eq!(reason(edit, &raw, Some(&ones)).as_deref(), Some("numerical: non-finite state"));
        }

        // TolFun: the range of the full history and the current costs.
        let full = base.strategy.fun_hist_len();
        let tol = 2f64.powi(-10);
        let flat: Vec<f64> = (0..lambda).map(|k| if k == 1 { tol } else { 0.0 }).collect();
        assert_eq!(reason(&|s| s.fun_hist = vec![0.0; full], &flat, Some(&ones)).as_deref(), Some("tolfun"));
        assert_eq!(reason(&|s| s.fun_hist = vec![0.0; full - 1], &flat, Some(&ones)), None);
        let wide: Vec<f64> = (0..lambda).map(|k| if k == 1 { 2.0 * tol } else { 0.0 }).collect();
        assert_eq!(reason(&|s| s.fun_hist = vec![0.0; full], &wide, Some(&ones)), None);
        let older_worse = |s: &mut Strategy| {
            s.fun_hist = vec![0.0; full];
            s.fun_hist[0] = -tol;
        };
        assert_eq!(reason(&older_worse, &flat, Some(&ones)), None);

        // TolX: σ·max(|p_c,i|, √C_ii) below tol_x in every coordinate.
        let tol_x = 2f64.powi(-20);
        assert_eq!(reason(&|s| s.sigma = tol_x / 2.0, &raw, Some(&ones)).as_deref(), Some("tolx"));
        assert_eq!(reason(&|s| s.sigma = tol_x, &raw, Some(&ones)), None);
        let one_path_long = |s: &mut Strategy| {
            s.sigma = tol_x / 2.0;
            s.pc[1] = 4.0;
        };
        assert_eq!(reason(&one_path_long, &raw, Some(&ones)), None);
        let one_variance_large = |s: &mut Strategy| {
            s.sigma = tol_x / 2.0;
            s.c[8] = 16.0;
        };
        assert_eq!(reason(&one_variance_large, &raw, Some(&ones)), None);

        // NoEffectAxis: 0.1σ along the principal axis `iteration mod n`,
        // here a short one (√λ = 1e-3) beside a mean of 1e14.
        let short_axis = |iteration: u64| {
            move |s: &mut Strategy| {
                s.mean[0] = 1e14;
                s.d[0] = 1e-3;
                s.iteration = iteration;
            }
        };
        assert_eq!(reason(&short_axis(3), &raw, Some(&ones)).as_deref(), Some("noeffectaxis"));
        assert_eq!(reason(&short_axis(4), &raw, Some(&ones)), None);
        // The step scales with σ (σ = 1e3 makes it 0.01, above half an ulp
        // of 1e14), and is added, as in `cmaes.m`: at 2^47, where the ulp
        // below is half the ulp above, +0.01 is lost and −0.01 is not.
        let large_sigma = |s: &mut Strategy| {
            short_axis(3)(s);
            s.d[0] = 1e-4;
            s.sigma = 1e3;
            s.sigma0 = 1e3;
        };
        assert_eq!(reason(&large_sigma, &raw, Some(&ones)), None);
        let power_of_two = |s: &mut Strategy| {
            s.mean[0] = 2f64.powi(47);
            s.d[0] = 0.1;
            s.iteration = 3;
        };
        assert_eq!(reason(&power_of_two, &raw, Some(&ones)).as_deref(), Some("noeffectaxis"));

        // NoEffectCoord: 0.2σ√C_ii in any one coordinate.
        assert_eq!(reason(&|s| s.mean[1] = 1e17, &raw, Some(&ones)).as_deref(), Some("noeffectcoord"));
        assert_eq!(reason(&|s| s.mean[1] = 1e14, &raw, Some(&ones)), None);
        // 0.2σ√C_ii with σ and C_ii apart from 1 (half an ulp of 1e14 is 0.0078).
        let coord = |sigma: f64, c11: f64| {
            move |s: &mut Strategy| {
                s.mean[1] = 1e14;
                s.sigma = sigma;
                s.c[4] = c11;
            }
        };
        assert_eq!(reason(&coord(1e-3, 4.0), &raw, Some(&ones)).as_deref(), Some("noeffectcoord"));
        assert_eq!(reason(&coord(1e-3, 1e-4), &raw, Some(&ones)).as_deref(), Some("noeffectcoord"));
        assert_eq!(reason(&coord(0.1, 1.0), &raw, Some(&ones)), None);
        // Added, not subtracted: at 2^47, +0.01 is lost and −0.01 is not.
        let power_of_two = |s: &mut Strategy| {
            s.mean[1] = 2f64.powi(47);
            s.sigma = 0.05;
        };
        assert_eq!(reason(&power_of_two, &raw, Some(&ones)).as_deref(), Some("noeffectcoord"));

        // ConditionCov: the largest eigenvalue over the smallest, wherever they are.
        assert_eq!(reason(none, &raw, Some(&[2.0, 1.5e4, 1.0])).as_deref(), Some("conditioncov"));
        assert_eq!(reason(none, &raw, Some(&[2.0, 1.5e4, 3.0])), None);
        assert_eq!(reason(none, &raw, Some(&[1.0, 1e4, 1.0])), None);

        // TolUpSigma: σ/σ₀ against tol_up_sigma·√λ_max.
        assert_eq!(reason(&|s| s.sigma = 25.0, &raw, Some(&[1.0, 4.0, 1.0])).as_deref(), Some("tolupsigma"));
        assert_eq!(reason(&|s| s.sigma = 19.0, &raw, Some(&[1.0, 4.0, 1.0])), None);
        assert_eq!(reason(&|s| s.sigma = 20.0, &raw, Some(&[1.0, 4.0, 1.0])), None, "at the threshold");
        let larger_start = |s: &mut Strategy| {
            s.sigma = 25.0;
            s.sigma0 = 2.0;
        };
        assert_eq!(reason(&larger_start, &raw, Some(&[1.0, 4.0, 1.0])), None);

        // Stagnation: the newest 30 % of both the best and the median costs
        // no better than the oldest 30 %, once the window is long enough.
        let len = base.strategy.stagnation_min_len();
        let trend = |slope: f64| (0..len).map(|i| 10.0 + slope * i as f64).collect::<Vec<f64>>();
        let histories = |best: Vec<f64>, median: Vec<f64>| {
            move |s: &mut Strategy| {
                s.best_hist = best.clone();
                s.median_hist = median.clone();
            }
        };
        assert_eq!(reason(&histories(trend(0.01), trend(0.0)), &raw, Some(&ones)).as_deref(), Some("stagnation"));
        assert_eq!(reason(&histories(trend(-0.01), trend(0.01)), &raw, Some(&ones)), None);
        assert_eq!(reason(&histories(trend(0.01), trend(-0.01)), &raw, Some(&ones)), None);
        let short = |s: &mut Strategy| {
            s.best_hist = vec![1.0; len - 1];
            s.median_hist = vec![1.0; len - 1];
        };
        assert_eq!(reason(&short, &raw, Some(&ones)), None);
        // Only the oldest and newest 30 % count: a worse middle does not.
        let w = (0.3 * len as f64).ceil() as usize;
        let middle: Vec<f64> = (0..len).map(|i| if i < w { 10.0 } else if i < len - w { 20.0 } else { 9.0 }).collect();
        assert_eq!(reason(&histories(middle.clone(), middle), &raw, Some(&ones)), None);
        // The medians of the two 30 % windows, not their end entries.
        let ends: Vec<f64> = (0..len)
            .map(|i| if i == 0 { 5.0 } else if i == len - 1 { 12.0 } else if i < w { 10.0 } else { 9.0 })
            .collect();
        assert_eq!(reason(&histories(ends.clone(), ends), &raw, Some(&ones)), None);
    }
}
