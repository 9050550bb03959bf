//! Counter-based random streams: a fresh generator for every (master seed,
//! generation, purpose, index).
//!
//! The optimisers never keep one generator running through a run. Each random
//! process (the initial population, the selection draw of individual `i` in
//! generation `g`, the mutation of that individual, the normal vector of
//! CMA-ES sample `k`, ...) gets its own [`Xoshiro256PlusPlus`] seeded from the
//! master seed and the coordinates of the draw, mixed by [`derive_seed`]. So
//! the random numbers do not depend on the order in which anything runs
//! (results are the same whatever the number of threads), and a run resumed
//! from a checkpoint needs no generator state: the generation number is
//! enough.
//!
//! Normal deviates are drawn with Marsaglia's polar method from the uniform
//! `f64`s of `rand` (53-bit, in `[0, 1)`), so the values depend only on
//! xoshiro256++, `rand`'s uniform `f64` and the platform's `ln`/`sqrt`.

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The SplitMix64 output function (Steele, Lea & Flood 2014): adds the golden
/// gamma and applies the variant-13 finaliser. A bijection of `u64` with good
/// avalanche, used to mix seeds.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Mixes a master seed with the coordinates of a random process into one
/// 64-bit seed: `h = sm(sm(sm(sm(master) ^ generation) ^ purpose) ^ index)`
/// with `sm` = [`splitmix64`]. Each step is a bijection of the running hash,
/// so distinct inputs collide only by chance (about 2⁻⁶⁴ per pair).
pub fn derive_seed(master: u64, generation: u64, purpose: u64, index: u64) -> u64 {
    let mut h = splitmix64(master);
    h = splitmix64(h ^ generation);
    h = splitmix64(h ^ purpose);
    splitmix64(h ^ index)
}

/// A fresh generator for one random process, seeded (through the SplitMix64
/// expansion of `Xoshiro256PlusPlus::seed_from_u64`) with
/// [`derive_seed`]`(master, generation, purpose, index)`.
pub fn stream(master: u64, generation: u64, purpose: u64, index: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(derive_seed(master, generation, purpose, index))
}

/// A pair of independent standard normal deviates by Marsaglia's polar
/// method (rejection of uniform points outside the unit disc).
pub fn normal_pair<R: Rng + ?Sized>(rng: &mut R) -> (f64, f64) {
    loop {
        let u = 2.0 * rng.random::<f64>() - 1.0;
        let v = 2.0 * rng.random::<f64>() - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            let f = (-2.0 * s.ln() / s).sqrt();
            return (u * f, v * f);
        }
    }
}

/// `n` independent standard normal deviates (pairs from [`normal_pair`]; the
/// second deviate of the last pair is dropped when `n` is odd).
pub fn standard_normals<R: Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let (a, b) = normal_pair(rng);
        out.push(a);
        out.push(b);
    }
    out.truncate(n);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn splitmix_reference_values() {
        // First outputs of the reference SplitMix64 generator seeded with 0
        // (state advanced by the gamma before each output).
        let mut state = 0u64;
        let mut next = || {
            let out = splitmix64(state);
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            out
        };
        assert_eq!(next(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(next(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(next(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn derived_seeds_are_distinct_and_sensitive_to_every_input() {
        let mut seen = HashSet::new();
        for g in 0..50 {
            for p in 0..4 {
                for i in 0..50 {
                    assert!(seen.insert(derive_seed(7, g, p, i)));
                }
            }
        }
        let base = derive_seed(1, 2, 3, 4);
        assert_ne!(base, derive_seed(2, 2, 3, 4));
        assert_ne!(base, derive_seed(1, 3, 3, 4));
        assert_ne!(base, derive_seed(1, 2, 4, 4));
        assert_ne!(base, derive_seed(1, 2, 3, 5));
        // Swapping coordinates does not collide either.
        assert_ne!(derive_seed(0, 1, 2, 3), derive_seed(0, 2, 1, 3));
    }

    #[test]
    fn streams_are_reproducible() {
        let a: Vec<f64> = (0..5)
            .map(|_| 0.0)
            .scan(stream(3, 4, 5, 6), |r, _| Some(r.random()))
            .collect();
        let b: Vec<f64> = (0..5)
            .map(|_| 0.0)
            .scan(stream(3, 4, 5, 6), |r, _| Some(r.random()))
            .collect();
        assert_eq!(a, b);
        assert_eq!(
            standard_normals(&mut stream(1, 1, 1, 1), 7),
            standard_normals(&mut stream(1, 1, 1, 1), 7)
        );
        assert_eq!(standard_normals(&mut stream(1, 1, 1, 1), 7).len(), 7);
    }

    #[test]
    fn normals_have_standard_moments() {
        let mut n = 0.0;
        let (mut m1, mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..20_000 {
            for z in standard_normals(&mut stream(11, 0, 0, i), 10) {
                n += 1.0;
                m1 += z;
                m2 += z * z;
                m3 += z * z * z;
                m4 += z * z * z * z;
            }
        }
        let (m1, m2, m3, m4) = (m1 / n, m2 / n, m3 / n, m4 / n);
        assert!(m1.abs() < 0.01, "mean {m1}");
        assert!((m2 - 1.0).abs() < 0.01, "variance {m2}");
        assert!(m3.abs() < 0.03, "skewness {m3}");
        assert!((m4 - 3.0).abs() < 0.06, "kurtosis {m4}");
    }
}
