//! Population-based optimisers for the swing controls, behind one ask/tell
//! interface, and a [`Runner`] that drives them.
//!
//! The objective of the project is the horizontal clubhead speed at impact of
//! a simulated downswing (minus penalties) as a function of 4 to 8 muscle
//! onset/duration times. One evaluation is a whole simulation, so the methods
//! here are population based: every generation the optimiser is *asked* for a
//! batch of candidate control vectors, the [`Runner`] evaluates the batch in
//! parallel with rayon and *tells* the optimiser the scores. Two methods are
//! provided:
//!
//! * [`GeneticAlgorithm`]: the genetic algorithm of the
//!   thesis (Appendix D), transcribed exactly, generalised to any number of
//!   genes.
//! * [`Cmaes`]: Hansen's (μ/μ_w, λ) CMA-ES with box bounds and
//!   IPOP restarts (the population doubles at each restart).
//!
//! Conventions shared by everything in this module:
//!
//! * **Direction.** The [`Runner`] maximises by default (the clubhead speed);
//!   [`Direction::Minimize`] turns it into a minimiser. Optimisers themselves
//!   only ever see *scores*, where higher is better.
//! * **Failures.** A failed evaluation (the objective returned `None`, an
//!   `Err`, a non-finite value, or panicked) is scored as the worst possible
//!   value, `f64::NEG_INFINITY` as a score (−∞ when maximising, +∞ when
//!   minimising). Failures never abort a run; they are counted in the report.
//! * **Determinism.** Every random draw comes from a fresh generator derived
//!   from (master seed, generation, purpose, index), see [`random`]; nothing
//!   random is carried from one generation to the next. Results are therefore
//!   bit-identical whatever the number of rayon threads, and a run resumed
//!   from a checkpoint needs no generator state.
//! * **Checkpoints.** The runner can write the complete state after every
//!   generation (atomically) and [`Runner::resume`] continues such a run with
//!   exactly the result of an uninterrupted one. Floats in checkpoints are
//!   written as strings holding Rust's shortest round-trip representation,
//!   because serde_json's default float parser is not correctly rounded
//!   (see [`exact`]).
//!   A checkpoint is a file anyone can edit, so resuming checks every field
//!   ([`Optimizer::validate`]) before the state is used: a damaged or edited
//!   checkpoint is an [`OptimizeError::Invalid`], never a panic or a run
//!   that silently continues from nonsense.

pub mod bounds;
pub mod cmaes;
mod eigen;
mod exact;
pub mod ga;
pub mod random;
pub mod runner;

use serde::{Deserialize, Serialize};

pub use bounds::{Bounds, ConfigError};
pub use cmaes::{Cmaes, CmaesConfig, RestartMean, RestartRegime, RunSummary, StrategyParameters};
pub use ga::{GaConfig, GeneticAlgorithm};
pub use runner::{
    Best, GenerationRecord, Limits, ObjectiveValue, OptimizeError, Progress, Report, Runner,
    StopReason,
};

/// The largest population (candidates per generation) any optimiser here
/// accepts, from its configuration, from a checkpoint, or by growing it at
/// a restart.
///
/// Every candidate is a whole simulation: the thesis's complete GA run is
/// 400 000 of them, so a single generation of more than 100 000 is far
/// beyond any budget this project runs, and a larger value can only come
/// from a damaged checkpoint or runaway restart growth. Without a cap, such
/// a value makes `ask` try to allocate λ sample vectors (and CMA-ES μ
/// weights) at once and the process aborts, which no caller can handle.
pub const MAX_POPULATION: usize = 100_000;

/// The ask/tell interface shared by the optimisers.
///
/// A generation is one call to [`ask`](Optimizer::ask) followed by one call to
/// [`tell`](Optimizer::tell) with the scores of exactly the candidates `ask`
/// returned, in the same order. Scores follow the *higher is better*
/// convention, and a failed evaluation is scored `f64::NEG_INFINITY`; the
/// [`Runner`] takes care of both (and of the sign when minimising).
///
/// Implementations must make `ask` a pure function of the state (it may be
/// called, and its answer discarded, without changing the run), and must take
/// all their randomness from [`random::stream`] keyed by their seed and their
/// generation counter, so that results do not depend on thread counts and so
/// that the serialised state is enough to resume a run.
pub trait Optimizer {
    /// Number of decision variables of each candidate.
    fn dimension(&self) -> usize;

    /// The candidates of the next generation. Calling it again without
    /// [`tell`](Optimizer::tell) returns the same candidates.
    fn ask(&self) -> Vec<Vec<f64>>;

    /// Feeds back the scores (higher is better, `f64::NEG_INFINITY` for a
    /// failure) of the candidates returned by [`ask`](Optimizer::ask), in the
    /// same order, and advances the optimiser by one generation.
    ///
    /// # Panics
    ///
    /// May panic if `candidates` or `scores` do not match the last `ask`.
    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]);

    /// `Some(reason)` once the method has nothing more to do (the thesis GA
    /// after its last scheduled generation, CMA-ES after its last restart).
    fn finished(&self) -> Option<String>;

    /// Checks that every field of the state is consistent with the
    /// configuration and the dimension (vector lengths, finite values,
    /// counters, sizes within [`MAX_POPULATION`], ...), so that `ask` and
    /// `tell` can neither panic, nor abort on a huge allocation, nor go on
    /// from a state no run could have reached.
    ///
    /// States built by the constructors and advanced by `tell` always pass;
    /// the check exists because a deserialised state (a checkpoint, which
    /// is a text file) bypasses the constructors. [`Runner::resume`] calls
    /// it.
    ///
    /// # Errors
    ///
    /// The first problem found, as `"field: what is wrong"`, the field
    /// named by its path in the serialised state (`"config.bounds"`,
    /// `"strategy.sigma"`, `"population[3]"`).
    fn validate(&self) -> Result<(), String>;
}

/// `field: has L entries, expected N`, for [`Optimizer::validate`].
pub(crate) fn check_len<T>(field: &str, v: &[T], n: usize) -> Result<(), String> {
    if v.len() == n {
        Ok(())
    } else {
        Err(format!("{field}: has {} entries, expected {n}", v.len()))
    }
}

/// The first non-finite entry, for [`Optimizer::validate`].
pub(crate) fn check_finite(field: &str, v: &[f64]) -> Result<(), String> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!("{field}[{i}]: {:?} is not finite", v[i])),
    }
}

/// Length and finiteness of a state vector, for [`Optimizer::validate`].
pub(crate) fn check_vector(field: &str, v: &[f64], n: usize) -> Result<(), String> {
    check_len(field, v, n)?;
    check_finite(field, v)
}

/// A finite, strictly positive scalar, for [`Optimizer::validate`].
pub(crate) fn check_positive(field: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(format!("{field}: {x:?} is not a finite positive number"))
    }
}

/// A configuration error as a located validation message: `prefix.what:
/// reason`.
pub(crate) fn config_message(prefix: &str, e: &ConfigError) -> String {
    match e {
        ConfigError::DimensionMismatch {
            what,
            expected,
            found,
        } => format!("{prefix}.{what}: has {found} entries, expected {expected}"),
        ConfigError::Invalid { what, reason } => format!("{prefix}.{what}: {reason}"),
    }
}

/// Whether the [`Runner`] maximises (the default: clubhead speed) or
/// minimises the objective.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// Higher objective values are better; failures count as −∞.
    #[default]
    Maximize,
    /// Lower objective values are better; failures count as +∞.
    Minimize,
}

impl Direction {
    /// The score (higher is better) of an objective value.
    pub fn score(self, objective: f64) -> f64 {
        match self {
            Direction::Maximize => objective,
            Direction::Minimize => -objective,
        }
    }

    /// The objective value that has the given score (the inverse of
    /// [`score`](Direction::score)).
    pub fn objective(self, score: f64) -> f64 {
        self.score(score)
    }

    /// The objective value a failed evaluation stands for: −∞ when
    /// maximising, +∞ when minimising.
    pub fn worst(self) -> f64 {
        self.objective(f64::NEG_INFINITY)
    }

    /// Whether objective value `a` is strictly better than `b`.
    pub fn is_better(self, a: f64, b: f64) -> bool {
        self.score(a) > self.score(b)
    }
}

/// Checks that a seeded run gives the same result on one thread as on four
/// (compared as JSON, to the last bit), and another seed a different one.
#[cfg(test)]
pub(crate) fn assert_same_on_any_thread_count<R: serde::Serialize>(run: impl Fn(u64) -> R + Sync, seed: u64) {
    let json = |r: R| serde_json::to_string(&r).expect("serializes");
    let in_pool = |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool").install(|| json(run(seed)));
    let one = in_pool(1);
    assert_eq!(one, in_pool(4));
    assert_ne!(one, json(run(seed + 1)));
}
