//! The genetic algorithm of the thesis (Appendix D, Matlab), transcribed
//! exactly and generalised from 4 genes to any number.
//!
//! This is the method whose results the thesis reports, so it is kept
//! bit-for-bit faithful to the Matlab listing where that is well defined, and
//! every place where the listing is ambiguous or cannot work (non-positive
//! fitness, failed simulations, roundoff in the cumulative sum) is resolved
//! in a documented way that reduces to the listing in the thesis's own
//! setting (all fitnesses positive). The algorithm, per generation `gen =
//! 1..maxgens`:
//!
//! 1. The population is `.25*rand` (genes uniform in `[0, 0.25]`) in
//!    generation 1, the previous generation's `newpop` afterwards.
//! 2. Every individual is evaluated (the fitness, `velocity`).
//! 3. `relfit = velocity/sum(velocity)`, `cumfit = cumsum(relfit)`.
//! 4. The best individual (the last of the maxima, as Matlab's stable
//!    ascending `sort` puts it at `b(popsize)`) is copied unaltered into
//!    `newpop(1)`.
//! 5. For `i = 2..popsize` a parent is drawn by roulette wheel with `x =
//!    rand` (see [`GeneticAlgorithm`] for the exact interval rule) and mutated
//!    gene-wise: `gene + m*k*s`, `k` uniform in `{0,1,2,3}` (`randint(1,n,[0,3])`)
//!    and `s` uniform in `{−1, +1}` (`randsrc`). The step `m` is `m1 = .00859`
//!    while `gen < maxgens/3`, `m2 = .00234` while `gen < maxgens/1.5`, then
//!    `m3 = .00118` ([`mutation_step`]).
//!
//! The overall best is tracked by the [`Runner`](super::Runner). There is no
//! crossover in the thesis's algorithm.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::bounds::{Bounds, ConfigError};
use super::random::stream;
use super::{MAX_POPULATION, Optimizer, check_len, check_vector, config_message, exact};

const PURPOSE_INIT: u64 = 0x6741_0001;
const PURPOSE_SELECT: u64 = 0x6741_0002;
const PURPOSE_MUTATE: u64 = 0x6741_0003;

/// Settings of the thesis GA. [`GaConfig::thesis`] gives the thesis's values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaConfig {
    /// `popsize`, 200 in the thesis.
    pub population_size: usize,
    /// `maxgens`, 2000 in the thesis. The algorithm finishes after this many
    /// generations, and the mutation schedule is in thirds of it.
    pub max_generations: u64,
    /// `[m1, m2, m3]`, `[.00859, .00234, .00118]` in the thesis (seconds,
    /// for muscle timing genes).
    #[serde(with = "exact")]
    pub mutation_steps: [f64; 3],
    /// Lower corner of the uniform initial population, 0 for every gene in
    /// the thesis.
    #[serde(with = "exact")]
    pub init_lower: Vec<f64>,
    /// Upper corner of the uniform initial population, 0.25 for every gene in
    /// the thesis. Its length is the number of genes.
    #[serde(with = "exact")]
    pub init_upper: Vec<f64>,
    /// Optional bounds; genes are clamped into them after mutation (and the
    /// initial population is clamped too). The thesis has none (its onsets
    /// cannot be negative only by the objective's construction); a caller
    /// that wants "onsets ≥ 0" passes a lower bound of 0 and an upper bound
    /// of +∞.
    pub bounds: Option<Bounds>,
    /// How much weight the worst individual keeps when fitnesses must be
    /// shifted to make them positive, as a fraction of the generation's
    /// fitness range (see [`selection_weights`]). Default `1e-3`.
    #[serde(with = "exact")]
    pub shift_fraction: f64,
}

impl GaConfig {
    /// The thesis's settings for `genes` genes: population 200, 2000
    /// generations, steps `.00859/.00234/.00118`, genes initially uniform in
    /// `[0, 0.25]`, no bounds.
    pub fn thesis(genes: usize) -> Self {
        GaConfig {
            population_size: 200,
            max_generations: 2000,
            mutation_steps: [0.00859, 0.00234, 0.00118],
            init_lower: vec![0.0; genes],
            init_upper: vec![0.25; genes],
            bounds: None,
            shift_fraction: 1e-3,
        }
    }

    /// Number of genes.
    pub fn genes(&self) -> usize {
        self.init_upper.len()
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let n = self.genes();
        if n == 0 {
            return Err(ConfigError::invalid("genes", "at least one gene is needed"));
        }
        if self.init_lower.len() != n {
            return Err(ConfigError::DimensionMismatch {
                what: "init_lower",
                expected: n,
                found: self.init_lower.len(),
            });
        }
        if self
            .init_lower
            .iter()
            .zip(&self.init_upper)
            .any(|(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo <= hi))
        {
            return Err(ConfigError::invalid(
                "init_lower, init_upper",
                "needs finite init_lower <= init_upper",
            ));
        }
        if self.population_size == 0 {
            return Err(ConfigError::invalid(
                "population_size",
                "must be at least 1",
            ));
        }
        if self.population_size > MAX_POPULATION {
            return Err(ConfigError::invalid(
                "population_size",
                format!(
                    "{} exceeds the cap of {MAX_POPULATION} (see MAX_POPULATION)",
                    self.population_size
                ),
            ));
        }
        if self.max_generations == 0 {
            return Err(ConfigError::invalid(
                "max_generations",
                "must be at least 1",
            ));
        }
        if self
            .mutation_steps
            .iter()
            .any(|m| !(m.is_finite() && *m >= 0.0))
        {
            return Err(ConfigError::invalid(
                "mutation_steps",
                "must be finite and non-negative",
            ));
        }
        if !(self.shift_fraction.is_finite() && self.shift_fraction > 0.0) {
            return Err(ConfigError::invalid(
                "shift_fraction",
                "must be finite and positive",
            ));
        }
        if let Some(b) = &self.bounds {
            b.validate_for(n)?;
        }
        Ok(())
    }
}

/// The thesis GA as an ask/tell [`Optimizer`].
///
/// Generation `g` (1-based, as in Matlab) asks for the population `g` and,
/// when told its fitnesses, breeds population `g + 1`. After `max_generations`
/// generations it reports itself [finished](Optimizer::finished).
///
/// Choices where the Matlab listing is ambiguous or undefined:
///
/// * **Fitness for selection.** Fitness-proportional selection needs
///   positive fitness; the thesis assumes speeds are positive. The weights
///   are given by [`selection_weights`]: the scores themselves when every
///   successful score is positive (exactly the thesis), otherwise the scores
///   shifted by the generation's minimum so that the worst successful
///   individual keeps a small positive weight. Failed evaluations
///   (score −∞) get weight 0 and are never selected as parents; if every
///   evaluation failed, parents are drawn uniformly. Under
///   [`Direction::Minimize`](super::Direction::Minimize) the scores are the
///   negated objective values, so the shifted rule is the one that applies.
/// * **Roulette wheel.** With `x = rand` in `[0, 1)`, the parent is
///   individual 1 if `x < cumfit(1)`, else the *last* `j ≥ 2` with
///   `cumfit(j−1) <= x <= cumfit(j)` (the Matlab loop does not break, so a
///   later match overwrites an earlier one, which matters when `x` equals a
///   `cumfit` value). Zero-weight individuals are skipped. When no interval
///   contains `x` (roundoff leaves `cumfit(end) < 1`, where Matlab leaves the
///   parent unset) the last individual with non-zero weight is chosen.
///   `sum` and `cumsum` are sequential left-to-right sums.
/// * **Elitism.** The best individual is the last of the maxima (Matlab's
///   `sort` is stable and ascending, and `b(popsize)` is taken); failed
///   individuals are worst. It is re-evaluated every generation, as in the
///   listing.
/// * **Mutation** adds `(m*k)*s` with `k` uniform in `{0,1,2,3}` and `s = ±1`,
///   independently for every gene; `k = 0` (probability 1/4) leaves the gene
///   unchanged. Then the gene is clamped into the optional bounds.
/// * **Randomness.** The initial individual `i` uses the stream `(seed, 0,
///   init, i)`; in generation `g` the roulette draw of child `i` uses `(seed,
///   g, select, i)` and its mutation `(seed, g, mutate, i)` (see
///   [`random`](super::random)). The sequence of numbers therefore differs
///   from Matlab's single generator, as it must for thread-independence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeneticAlgorithm {
    config: GaConfig,
    seed: u64,
    generation: u64,
    #[serde(with = "exact")]
    population: Vec<Vec<f64>>,
}

impl GeneticAlgorithm {
    /// The GA with its initial population (generation 1), drawn from `seed`.
    ///
    /// # Errors
    ///
    /// If the configuration is inconsistent (no genes, mismatched lengths,
    /// empty population, negative steps, ...).
    pub fn new(config: GaConfig, seed: u64) -> Result<Self, ConfigError> {
        config.validate()?;
        let population = (0..config.population_size)
            .map(|i| {
                let mut rng = stream(seed, 0, PURPOSE_INIT, i as u64);
                let mut x: Vec<f64> = config
                    .init_lower
                    .iter()
                    .zip(&config.init_upper)
                    .map(|(&lo, &hi)| lo + (hi - lo) * rng.random::<f64>())
                    .collect();
                if let Some(b) = &config.bounds {
                    b.clamp(&mut x);
                }
                x
            })
            .collect();
        Ok(GeneticAlgorithm {
            config,
            seed,
            generation: 1,
            population,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GaConfig {
        &self.config
    }

    /// The master seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The (1-based) generation of the population that is asked next.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The population that is asked next.
    pub fn population(&self) -> &[Vec<f64>] {
        &self.population
    }

    /// The mutation step used when breeding from generation `generation`.
    pub fn mutation_step(&self, generation: u64) -> f64 {
        mutation_step(
            self.config.mutation_steps,
            generation,
            self.config.max_generations,
        )
    }
}

/// The thesis's mutation schedule: `m1` if `gen < maxgens/3`, `m2` if
/// `maxgens/3 <= gen < maxgens/1.5`, `m3` otherwise, with the divisions done
/// in `f64` as Matlab does. For 2000 generations: `m1` for generations
/// 1–666, `m2` for 667–1333, `m3` for 1334–2000.
pub fn mutation_step(steps: [f64; 3], generation: u64, max_generations: u64) -> f64 {
    let g = generation as f64;
    let max = max_generations as f64;
    if g < max / 3.0 {
        steps[0]
    } else if g < max / 1.5 {
        steps[1]
    } else {
        steps[2]
    }
}

/// The roulette-wheel weights of a generation's scores (higher is better,
/// `f64::NEG_INFINITY` for failures).
///
/// * Every successful score positive (the thesis's assumption): the weights
///   are the scores, unchanged, and failures weigh 0.
/// * Otherwise the successful scores are shifted: `w = score − min + δ` with
///   `min` the generation's lowest successful score and `δ = shift_fraction
///   × (max − min)` (or `δ = 1` when all successful scores are equal), so the
///   worst successful individual keeps the small relative weight
///   `≈ shift_fraction`; failures weigh 0.
/// * No success at all: every weight is 1 (uniform selection).
pub fn selection_weights(scores: &[f64], shift_fraction: f64) -> Vec<f64> {
    let ok = |s: &f64| s.is_finite();
    let mut finite = scores.iter().copied().filter(ok).peekable();
    if finite.peek().is_none() {
        return vec![1.0; scores.len()];
    }
    let (min, max) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
        (lo.min(s), hi.max(s))
    });
    if min > 0.0 {
        return scores
            .iter()
            .map(|&s| if ok(&s) { s } else { 0.0 })
            .collect();
    }
    let range = max - min;
    let delta = if range > 0.0 {
        shift_fraction * range
    } else {
        1.0
    };
    scores
        .iter()
        .map(|&s| if ok(&s) { s - min + delta } else { 0.0 })
        .collect()
}

/// Matlab's `cumsum(velocity / sum(velocity))`, summed left to right.
fn cumulative_fitness(weights: &[f64]) -> Vec<f64> {
    let total: f64 = weights.iter().fold(0.0, |a, &w| a + w);
    let mut acc = 0.0;
    weights
        .iter()
        .map(|&w| {
            acc += w / total;
            acc
        })
        .collect()
}

/// The roulette-wheel rule of the listing (0-based indices here): see
/// [`GeneticAlgorithm`].
fn select_parent(cumfit: &[f64], weights: &[f64], x: f64) -> usize {
    if weights[0] > 0.0 && x < cumfit[0] {
        return 0;
    }
    for j in (1..cumfit.len()).rev() {
        if weights[j] > 0.0 && x <= cumfit[j] && x >= cumfit[j - 1] {
            return j;
        }
    }
    // x beyond every interval (roundoff): the last selectable individual.
    weights
        .iter()
        .rposition(|&w| w > 0.0)
        .unwrap_or(weights.len() - 1)
}

/// Index of the last maximum (Matlab's `b(popsize)` after `sort`).
fn elite_index(scores: &[f64]) -> usize {
    let mut best = 0;
    for (i, &s) in scores.iter().enumerate() {
        if s >= scores[best] {
            best = i;
        }
    }
    best
}

impl Optimizer for GeneticAlgorithm {
    fn dimension(&self) -> usize {
        self.config.genes()
    }

    fn ask(&self) -> Vec<Vec<f64>> {
        self.population.clone()
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) {
        let n = self.population.len();
        assert_eq!(scores.len(), n, "one score per individual");
        debug_assert_eq!(candidates, self.population.as_slice());
        // NaN cannot come from the Runner; treat it as a failure anyway.
        let scores: Vec<f64> = scores
            .iter()
            .map(|&s| if s.is_nan() { f64::NEG_INFINITY } else { s })
            .collect();
        let generation = self.generation;
        let weights = selection_weights(&scores, self.config.shift_fraction);
        let cumfit = cumulative_fitness(&weights);
        let m = self.mutation_step(generation);
        let mut newpop = Vec::with_capacity(n);
        newpop.push(self.population[elite_index(&scores)].clone());
        for i in 1..n {
            let x = stream(self.seed, generation, PURPOSE_SELECT, i as u64).random::<f64>();
            let parent = select_parent(&cumfit, &weights, x);
            let mut rng = stream(self.seed, generation, PURPOSE_MUTATE, i as u64);
            let mut child = self.population[parent].clone();
            for gene in &mut child {
                let k = rng.random_range(0..4u32) as f64;
                let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
                *gene += m * k * s;
            }
            if let Some(b) = &self.config.bounds {
                b.clamp(&mut child);
            }
            newpop.push(child);
        }
        self.population = newpop;
        self.generation += 1;
    }

    fn validate(&self) -> Result<(), String> {
        let config = &self.config;
        if let Some(b) = &config.bounds {
            b.validate().map_err(|e| format!("config.bounds: {e}"))?;
        }
        config.validate().map_err(|e| config_message("config", &e))?;
        // Generation 1 is the initial population; `max_generations + 1`
        // means finished, and nothing advances it further.
        if !(1..=config.max_generations.saturating_add(1)).contains(&self.generation) {
            return Err(format!(
                "generation: {} is outside 1..={} (config.max_generations + 1)",
                self.generation,
                config.max_generations.saturating_add(1)
            ));
        }
        // `tell` adds one to it.
        if self.generation == u64::MAX {
            return Err("generation: at the largest u64".into());
        }
        check_len("population", &self.population, config.population_size)
            .map_err(|e| format!("{e} (config.population_size)"))?;
        let n = config.genes();
        for (i, x) in self.population.iter().enumerate() {
            check_vector(&format!("population[{i}]"), x, n)?;
            // Every individual was clamped into the bounds when it was made.
            if let Some(b) = &config.bounds
                && !b.contains(x)
            {
                return Err(format!("population[{i}]: lies outside config.bounds"));
            }
        }
        Ok(())
    }

    fn finished(&self) -> Option<String> {
        (self.generation > self.config.max_generations).then(|| {
            format!(
                "completed the {} generations of the thesis schedule",
                self.config.max_generations
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::{Direction, Limits, Runner, StopReason};

    fn peak(x: &[f64]) -> f64 {
        10.0 - x.iter().map(|v| (v - 0.1).powi(2)).sum::<f64>()
    }

    /// A small GA whose population is set by hand.
    fn ga_with(population: Vec<Vec<f64>>) -> GeneticAlgorithm {
        let mut config = GaConfig::thesis(population[0].len());
        config.population_size = population.len();
        config.max_generations = 30;
        let mut ga = GeneticAlgorithm::new(config, 7).unwrap();
        ga.population = population;
        ga
    }

    /// The elite of the next generation is the best individual, unchanged,
    /// wherever it stands in the population: first, inside or last.
    #[test]
    fn tell_carries_the_best_individual_unchanged_into_the_next_generation() {
        let population: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64, 0.5 * i as f64]).collect();
        for best in 0..6 {
            let mut ga = ga_with(population.clone());
            let scores: Vec<f64> = (0..6).map(|i| if i == best { 5.0 } else { i as f64 * 0.1 }).collect();
            ga.tell(&population, &scores);
            assert_eq!(ga.population()[0], population[best], "best at {best}");
            assert_eq!(ga.population().len(), 6);
        }
    }

    /// Ties go to the last of the best (Matlab's `b(popsize)` after `sort`);
    /// failed (NaN, -∞) individuals are never the elite while one succeeds.
    #[test]
    fn ties_for_the_best_go_to_the_last_and_failures_never_lead() {
        let population: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64]).collect();
        let mut ga = ga_with(population.clone());
        ga.tell(&population, &[1.0, 3.0, 2.0, 3.0, 0.0, -1.0]);
        assert_eq!(ga.population()[0], population[3]);
        let mut ga = ga_with(population.clone());
        ga.tell(&population, &[f64::NAN, -2.0, f64::NEG_INFINITY, -3.0, f64::NAN, f64::NEG_INFINITY]);
        assert_eq!(ga.population()[0], population[1]);
        assert_eq!(elite_index(&[2.0, 2.0, 2.0]), 2);
    }

    /// End to end, generation after generation: each generation's first
    /// individual is the previous one's best, so the best score never falls,
    /// and the children are mutated copies of scored parents (every gene a
    /// parent's plus a multiple 0..3 of the generation's step).
    #[test]
    fn elitism_holds_over_a_whole_run_and_children_are_mutated_parents() {
        let mut config = GaConfig::thesis(3);
        config.population_size = 12;
        config.max_generations = 40;
        let mut ga = GeneticAlgorithm::new(config, 11).unwrap();
        assert_eq!(ga.seed(), 11);
        let mut best_so_far = f64::NEG_INFINITY;
        let mut first_best = None;
        for generation in 1..=40u64 {
            assert_eq!(ga.generation(), generation);
            let population = ga.ask();
            let scores: Vec<f64> = population.iter().map(|x| peak(x)).collect();
            let best = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            if generation > 1 {
                assert_eq!(scores[0], best_so_far, "generation {generation}: the elite keeps the best score");
            }
            assert!(best >= best_so_far, "generation {generation}: best fell from {best_so_far} to {best}");
            best_so_far = best;
            first_best.get_or_insert(best);
            let step = ga.mutation_step(generation);
            ga.tell(&population, &scores);
            for child in &ga.population()[1..] {
                let from_some_parent = population.iter().any(|p| {
                    p.iter().zip(child).all(|(a, b)| {
                        let k = ((b - a) / step).abs();
                        (k - k.round()).abs() < 1e-6 && k.round() <= 3.0
                    })
                });
                assert!(from_some_parent, "generation {generation}: {child:?} is no mutation of a parent");
            }
        }
        assert!(best_so_far > first_best.unwrap(), "progress: {best_so_far} from {first_best:?}");
    }

    /// The thesis's GA with its own settings (200 × 2000) finds the peak.
    /// (Over seeds 1–3 and 2024 the worst observed gene error was 2.1e-3 and
    /// the worst objective deficit 7.3e-6, both with 8 genes: fitness-
    /// proportional selection on values all close to 10 is weak, so progress
    /// comes mostly from elitism.)
    #[test]
    fn thesis_settings_find_the_peak() {
        for genes in [4, 8] {
            let ga = GeneticAlgorithm::new(GaConfig::thesis(genes), 2024).unwrap();
            let report = Runner::new(ga).run(|x: &[f64]| Some(peak(x))).unwrap();
            assert!(matches!(report.stop_reason, StopReason::Finished(_)));
            assert_eq!(report.generations, 2000);
            assert_eq!(report.evaluations, 400_000);
            let best = report.best.unwrap();
            for v in &best.x {
                assert!((v - 0.1).abs() < 3e-3, "genes {genes}: {:?}", best.x);
            }
            assert!(
                best.objective > 10.0 - genes as f64 * 4e-6,
                "{}",
                best.objective
            );
        }
    }

    /// Negative fitness everywhere takes the shifted-selection path.
    #[test]
    fn negative_fitness_is_shifted_and_optimised() {
        let mut config = GaConfig::thesis(4);
        config.max_generations = 300;
        let ga = GeneticAlgorithm::new(config, 7).unwrap();
        let report = Runner::new(ga)
            .with_direction(Direction::Minimize)
            .run(|x: &[f64]| Some(x.iter().map(|v| (v - 0.1).powi(2)).sum::<f64>() + 1.0))
            .unwrap();
        let best = report.best.unwrap();
        assert!(best.objective < 1.0 + 1e-4, "{}", best.objective);
    }

    #[test]
    fn mutation_schedule_is_in_thirds() {
        let s = [1.0, 2.0, 3.0];
        let at = |g| mutation_step(s, g, 2000);
        assert_eq!(
            (at(1), at(666), at(667), at(1333), at(1334), at(2000)),
            (1.0, 1.0, 2.0, 2.0, 3.0, 3.0)
        );
        // Exact thirds: maxgens/3 = 3 and maxgens/1.5 = 6 belong to the next step.
        let at9 = |g| mutation_step(s, g, 9);
        let steps: Vec<f64> = (1..=9).map(at9).collect();
        assert_eq!(steps, vec![1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0, 3.0]);
        let ga = GeneticAlgorithm::new(GaConfig::thesis(4), 0).unwrap();
        assert_eq!(ga.mutation_step(1), 0.00859);
        assert_eq!(ga.mutation_step(700), 0.00234);
        assert_eq!(ga.mutation_step(1999), 0.00118);
    }

    /// Breeding from a uniform population shows the mutation steps: every
    /// gene moves by m·k with k in {-3..3}, P(0) = 1/4, P(±k) = 1/8, and the
    /// elite is copied unaltered.
    #[test]
    fn mutation_steps_have_the_thesis_distribution() {
        for (generation, m) in [
            (1, 0.00859),
            (666, 0.00859),
            (667, 0.00234),
            (1333, 0.00234),
            (1334, 0.00118),
            (2000, 0.00118),
        ] {
            let mut config = GaConfig::thesis(4);
            config.population_size = 4001;
            let mut ga = GeneticAlgorithm::new(config, generation).unwrap();
            ga.generation = generation;
            ga.population = vec![vec![0.1; 4]; 4001];
            let mut scores = vec![30.0; 4001];
            scores[17] = 31.0; // elite
            ga.population[17] = vec![0.2; 4];
            let candidates = ga.population.clone();
            ga.tell(&candidates, &scores);
            assert_eq!(ga.population[0], vec![0.2; 4]);
            let mut counts = [0usize; 7];
            for child in &ga.population[1..] {
                for &v in child {
                    // Children of the elite (weight 31/120031) are rare; skip them.
                    let base = if (v - 0.2).abs() < 0.05 { 0.2 } else { 0.1 };
                    let k = (v - base) / m;
                    let r = k.round();
                    assert!(
                        (k - r).abs() < 1e-9 && r.abs() <= 3.0,
                        "generation {generation}: delta {} is not m*k",
                        v - base
                    );
                    counts[(r + 3.0) as usize] += 1;
                }
            }
            let total = 4000.0 * 4.0;
            for (i, &c) in counts.iter().enumerate() {
                let p = if i == 3 { 0.25 } else { 0.125 };
                assert!(
                    (c as f64 / total - p).abs() < 0.015,
                    "generation {generation}: k={} frequency {}",
                    i as i32 - 3,
                    c as f64 / total
                );
            }
            // The exact arithmetic of the listing: parent + (m*k)*s.
            assert!(ga.population[1..].iter().flatten().all(|&v| {
                let base = if (v - 0.2).abs() < 0.05 { 0.2 } else { 0.1 };
                (-3..=3).any(|k| v == base + m * (k as f64).abs() * (k as f64).signum())
            }));
        }
    }

    /// A literal transcription of the Matlab selection loop (1-based).
    fn matlab_parent(cumfit: &[f64], x: f64) -> Option<usize> {
        let popsize = cumfit.len();
        let mut parent = None;
        for j in 2..=popsize {
            if x < cumfit[0] {
                parent = Some(1);
            } else if x <= cumfit[j - 1] && x >= cumfit[j - 2] {
                parent = Some(j);
            }
        }
        parent
    }

    /// The wheel: each individual's share of [0, 1) is its weight's share
    /// (the Matlab comparison above shares `cumulative_fitness`, so it
    /// cannot see a wrong one).
    #[test]
    fn the_wheel_gives_each_individual_its_weights_share() {
        assert_eq!(cumulative_fitness(&[1.0, 2.0, 1.0]), vec![0.25, 0.75, 1.0]);
        let w = [1.0, 3.0, 0.0, 4.0];
        let cumfit = cumulative_fitness(&w);
        let n = 80_000;
        let mut counts = [0usize; 4];
        for i in 0..n {
            counts[select_parent(&cumfit, &w, (i as f64 + 0.5) / n as f64)] += 1;
        }
        for k in 0..4 {
            let share = counts[k] as f64 / n as f64;
            assert!((share - w[k] / 8.0).abs() < 1e-4, "individual {k}: {share} of the wheel, weight {}", w[k]);
        }
    }

    #[test]
    fn roulette_matches_the_matlab_loop() {
        for seed in 0..200 {
            let mut r = stream(seed, 0, 0, 0);
            let n = 2 + (seed as usize % 30);
            let w: Vec<f64> = (0..n).map(|_| 30.0 + 10.0 * r.random::<f64>()).collect();
            let cumfit = cumulative_fitness(&w);
            let mut xs: Vec<f64> = (0..500).map(|_| r.random::<f64>()).collect();
            xs.extend(cumfit.iter().copied()); // exact boundaries
            xs.push(0.0);
            for x in xs {
                let ours = select_parent(&cumfit, &w, x);
                match matlab_parent(&cumfit, x) {
                    Some(j) => assert_eq!(ours + 1, j, "x = {x}"),
                    None => assert_eq!(ours, n - 1),
                }
            }
        }
        // Roundoff quirk: x beyond cumfit(end) selects the last individual.
        let cumfit = [0.5, 0.999_999_999];
        assert_eq!(select_parent(&cumfit, &[1.0, 1.0], 0.999_999_999_5), 1);
        assert_eq!(matlab_parent(&cumfit, 0.999_999_999_5), None);
        // ...the last one that can be selected, past failures at the end;
        let cumfit = [0.5, 0.999_999_999, 0.999_999_999];
        assert_eq!(select_parent(&cumfit, &[1.0, 1.0, 0.0], 0.999_999_999_5), 1);
        // and the last of all when none can (not reached: selection_weights
        // gives every individual weight 1 when all failed).
        assert_eq!(select_parent(&cumulative_fitness(&[0.0, 0.0]), &[0.0, 0.0], 0.3), 1);
        // Zero weights (failures) are never selected.
        let w = [0.0, 2.0, 0.0, 2.0, 0.0];
        let cumfit = cumulative_fitness(&w);
        for x in [0.0, 0.25, 0.5, 0.75, 0.999, 1.0] {
            let p = select_parent(&cumfit, &w, x);
            assert!(w[p] > 0.0, "x = {x} gave {p}");
        }
    }

    #[test]
    fn selection_weights_rules() {
        let inf = f64::NEG_INFINITY;
        assert_eq!(
            selection_weights(&[3.0, 1.0, 2.0], 1e-3),
            vec![3.0, 1.0, 2.0]
        );
        assert_eq!(
            selection_weights(&[3.0, inf, 2.0], 1e-3),
            vec![3.0, 0.0, 2.0]
        );
        let w = selection_weights(&[-1.0, 1.0, 0.0, inf], 1e-3);
        assert_eq!(w, vec![0.002, 2.002, 1.002, 0.0]);
        // A zero score is not positive: shifted, it keeps its small chance.
        assert_eq!(selection_weights(&[0.0, 2.0], 1e-3), vec![0.002, 2.002]);
        assert_eq!(
            selection_weights(&[-5.0, -5.0, inf], 1e-3),
            vec![1.0, 1.0, 0.0]
        );
        assert_eq!(selection_weights(&[inf, inf], 1e-3), vec![1.0, 1.0]);
        assert_eq!(elite_index(&[1.0, 3.0, 2.0, 3.0, inf]), 3);
        assert_eq!(elite_index(&[inf, inf]), 1);
    }

    /// An objective that fails on part of the domain: failures are worst,
    /// counted, and the run completes.
    #[test]
    fn failing_objective_completes() {
        let mut config = GaConfig::thesis(4);
        config.max_generations = 200;
        let ga = GeneticAlgorithm::new(config, 3).unwrap();
        let report = Runner::new(ga)
            .run(|x: &[f64]| (x[0] <= 0.08).then(|| peak(x)))
            .unwrap();
        assert_eq!(report.generations, 200);
        assert!(report.failures > 0);
        let best = report.best.unwrap();
        assert!(best.x[0] <= 0.08 && best.x[0] > 0.07, "{:?}", best.x);
        assert!((peak(&best.x) - best.objective).abs() == 0.0);
    }

    #[test]
    fn bounds_clamp_after_mutation() {
        let mut config = GaConfig::thesis(4);
        config.max_generations = 200;
        config.bounds = Some(Bounds::new(vec![0.0; 4], vec![f64::INFINITY; 4]).unwrap());
        let ga = GeneticAlgorithm::new(config, 1).unwrap();
        // Optimum at negative onsets: the GA must stay at >= 0.
        let mut runner = Runner::new(ga);
        let report = runner
            .run(|x: &[f64]| Some(10.0 - x.iter().map(|v| (v + 0.1).powi(2)).sum::<f64>()))
            .unwrap();
        assert!(
            runner
                .optimizer()
                .population()
                .iter()
                .flatten()
                .all(|&v| v >= 0.0)
        );
        let best = report.best.unwrap();
        assert!(best.x.iter().all(|&v| v < 0.01), "{best:?}");
    }

    #[test]
    fn config_validation() {
        let mut c = GaConfig::thesis(4);
        c.init_lower.pop();
        assert!(GeneticAlgorithm::new(c, 0).is_err());
        let mut c = GaConfig::thesis(4);
        c.population_size = 0;
        assert!(GeneticAlgorithm::new(c, 0).is_err());
        assert!(GeneticAlgorithm::new(GaConfig::thesis(0), 0).is_err());
        let mut c = GaConfig::thesis(4);
        c.bounds = Some(Bounds::uniform(3, 0.0, 1.0).unwrap());
        assert!(GeneticAlgorithm::new(c, 0).is_err());
        let ga = GeneticAlgorithm::new(GaConfig::thesis(6), 0).unwrap();
        assert_eq!(ga.population().len(), 200);
        assert!(
            ga.population()
                .iter()
                .flatten()
                .all(|&v| (0.0..0.25).contains(&v))
        );
        assert_eq!(ga.dimension(), 6);
        // The population cap is inclusive.
        let mut c = GaConfig::thesis(4);
        c.population_size = MAX_POPULATION;
        assert!(c.validate().is_ok());
        c.population_size = MAX_POPULATION + 1;
        assert!(c.validate().is_err());
    }

    fn run_ga(seed: u64, gens: u64) -> crate::optimize::Report {
        let mut config = GaConfig::thesis(5);
        config.max_generations = gens;
        config.population_size = 60;
        let ga = GeneticAlgorithm::new(config, seed).unwrap();
        Runner::new(ga)
            .run(|x: &[f64]| (x[1] < 0.2).then(|| peak(x)))
            .unwrap()
    }

    #[test]
    fn identical_across_thread_counts() {
        crate::optimize::assert_same_on_any_thread_count(|seed| run_ga(seed, 80), 99);
    }

    /// A checkpoint of 6 generations of a small bounded GA.
    fn ga_checkpoint(dir: &std::path::Path) -> serde_json::Value {
        let mut config = GaConfig::thesis(4);
        config.max_generations = 30;
        config.population_size = 20;
        config.bounds = Some(Bounds::uniform(4, 0.0, 0.3).unwrap());
        let path = dir.join("ga.json");
        Runner::new(GeneticAlgorithm::new(config, 11).unwrap())
            .with_checkpoint(&path)
            .with_max_generations(6)
            .run(|x: &[f64]| (x[1] < 0.2).then(|| peak(x)))
            .unwrap();
        crate::optimize::runner::testing::load(&path)
    }

    #[test]
    fn tampered_checkpoints_are_located_errors() {
        use crate::optimize::runner::testing::{assert_invalid, temp_dir};
        use serde_json::json;
        let dir = temp_dir("ga-tamper");
        let original = ga_checkpoint(&dir);
        let check = |field: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            assert_invalid::<GeneticAlgorithm>(&original, &dir, field, |j| edit(&mut j["optimizer"]));
        };
        check("optimizer.config.bounds", &|o| {
            o["config"]["bounds"]["lower"][2] = json!("0.5");
        });
        check("optimizer.config.bounds", &|o| {
            o["config"]["bounds"]["upper"].as_array_mut().unwrap().pop();
        });
        check("optimizer.config.bounds", &|o| o["config"]["bounds"]["lower"][0] = json!("NaN"));
        check("optimizer.config.init_lower", &|o| {
            o["config"]["init_lower"].as_array_mut().unwrap().pop();
        });
        check("optimizer.config.init_lower, init_upper", &|o| o["config"]["init_upper"][1] = json!("-1"));
        check("optimizer.config.population_size", &|o| {
            o["config"]["population_size"] = json!(1_000_000_000_000u64);
        });
        check("optimizer.population", &|o| o["config"]["population_size"] = json!(21));
        check("optimizer.config.population_size", &|o| o["config"]["population_size"] = json!(0));
        check("optimizer.config.max_generations", &|o| o["config"]["max_generations"] = json!(0));
        check("optimizer.config.mutation_steps", &|o| o["config"]["mutation_steps"][1] = json!("NaN"));
        check("optimizer.config.mutation_steps", &|o| o["config"]["mutation_steps"][2] = json!("-0.001"));
        check("optimizer.config.shift_fraction", &|o| o["config"]["shift_fraction"] = json!("0"));
        check("optimizer.generation", &|o| o["generation"] = json!(0));
        check("optimizer.generation", &|o| o["generation"] = json!(32));
        check("optimizer.population", &|o| {
            o["population"].as_array_mut().unwrap().pop();
        });
        check("optimizer.population[3]", &|o| {
            o["population"][3].as_array_mut().unwrap().pop();
        });
        check("optimizer.population[3][1]", &|o| o["population"][3][1] = json!("NaN"));
        check("optimizer.population[4]", &|o| o["population"][4][0] = json!("-0.5"));
        // The runner's own state, with this optimiser's dimension.
        testing_runner_state(&original, &dir);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn testing_runner_state(original: &serde_json::Value, dir: &std::path::Path) {
        use crate::optimize::runner::testing::assert_invalid;
        use serde_json::json;
        let check = |field: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            assert_invalid::<GeneticAlgorithm>(original, dir, field, |j| edit(&mut j["state"]));
        };
        check("state.best.objective", &|s| s["best"]["objective"] = json!("1e300"));
        check("state.best.objective", &|s| s["best"]["objective"] = json!("NaN"));
        check("state.best.x", &|s| {
            s["best"]["x"].as_array_mut().unwrap().pop();
        });
        check("state.failures", &|s| s["failures"] = json!(s["evaluations"].as_u64().unwrap() + 1));
    }

    #[test]
    fn random_edits_of_a_checkpoint_never_panic() {
        let dir = crate::optimize::runner::testing::temp_dir("ga-fuzz");
        let original = ga_checkpoint(&dir);
        crate::optimize::runner::testing::fuzz::<GeneticAlgorithm>(&original, &dir, 300, 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resume_after_kill_matches_uninterrupted_run() {
        let dir = std::env::temp_dir().join(format!("gsim-ga-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let full = serde_json::to_string(&run_ga(5, 60)).unwrap();
        for k in [1u64, 17, 59] {
            let path = dir.join(format!("ga-{k}.json"));
            let snapshot = dir.join(format!("ga-{k}-at-kill.json"));
            let mut config = GaConfig::thesis(5);
            config.max_generations = 60;
            config.population_size = 60;
            let ga = GeneticAlgorithm::new(config, 5).unwrap();
            // The "kill": copy the checkpoint as it is after generation k,
            // then stop at once, mid-way through nothing.
            let p2 = path.clone();
            let s2 = snapshot.clone();
            let _ = Runner::new(ga)
                .with_checkpoint(&path)
                .with_limits(Limits::default())
                .with_progress(move |p| {
                    if p.generation == k {
                        std::fs::copy(&p2, &s2).unwrap();
                    }
                })
                .run(|x: &[f64]| (x[1] < 0.2).then(|| peak(x)))
                .unwrap();
            let mut resumed = Runner::<GeneticAlgorithm>::resume(&snapshot).unwrap();
            assert_eq!(resumed.generation(), k);
            let report = resumed
                .run(|x: &[f64]| (x[1] < 0.2).then(|| peak(x)))
                .unwrap();
            assert_eq!(
                serde_json::to_string(&report).unwrap(),
                full,
                "resumed after {k}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
