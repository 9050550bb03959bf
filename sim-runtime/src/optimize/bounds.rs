//! Per-variable box bounds and the configuration errors of the optimisers.
//!
//! Both optimisers accept optional bounds on the controls. The genetic
//! algorithm clamps each gene after mutation; CMA-ES evaluates the projection
//! of each sample onto the box and adds a penalty for the distance (see
//! [`Cmaes`](super::Cmaes)). A bound may be infinite on one side, e.g. "onsets
//! cannot be negative" is a lower bound of 0 with an upper bound of +∞.

use serde::{Deserialize, Serialize};

/// Lower and upper bounds for each variable, `lower[i] <= upper[i]`; either
/// may be infinite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    #[serde(with = "super::exact")]
    lower: Vec<f64>,
    #[serde(with = "super::exact")]
    upper: Vec<f64>,
}

impl Bounds {
    /// Bounds from the two corner vectors.
    ///
    /// # Errors
    ///
    /// If the lengths differ or are zero, if a bound is NaN, if `lower[i] >
    /// upper[i]`, or if a lower bound is +∞ or an upper bound −∞.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self, ConfigError> {
        let bounds = Bounds { lower, upper };
        bounds.validate()?;
        Ok(bounds)
    }

    /// [`validate`](Bounds::validate), and `n` variables: what an
    /// optimiser's configuration asks of bounds that may come from a
    /// checkpoint (deserialising skips [`Bounds::new`]).
    pub fn validate_for(&self, n: usize) -> Result<(), ConfigError> {
        self.validate()?;
        if self.dimension() != n {
            return Err(ConfigError::DimensionMismatch { what: "bounds", expected: n, found: self.dimension() });
        }
        Ok(())
    }

    /// Checks the invariants of [`Bounds::new`] again. Deserialisation
    /// bypasses the constructor, so bounds read from a checkpoint are only
    /// trustworthy after this: inverted or NaN bounds would make `clamp`
    /// panic, and mismatched lengths would silently ignore variables.
    ///
    /// # Errors
    ///
    /// As [`Bounds::new`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let (lower, upper) = (&self.lower, &self.upper);
        if lower.is_empty() {
            return Err(ConfigError::invalid("bounds", "no variables"));
        }
        if lower.len() != upper.len() {
            return Err(ConfigError::DimensionMismatch {
                what: "upper bounds",
                expected: lower.len(),
                found: upper.len(),
            });
        }
        for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
            if lo.is_nan()
                || hi.is_nan()
                || lo > hi
                || lo == f64::INFINITY
                || hi == f64::NEG_INFINITY
            {
                return Err(ConfigError::invalid(
                    "bounds",
                    format!("variable {i} has lower bound {lo} and upper bound {hi}"),
                ));
            }
        }
        Ok(())
    }

    /// The same bounds `[lower, upper]` for each of `n` variables.
    ///
    /// # Errors
    ///
    /// As [`Bounds::new`].
    pub fn uniform(n: usize, lower: f64, upper: f64) -> Result<Self, ConfigError> {
        Bounds::new(vec![lower; n], vec![upper; n])
    }

    /// Number of variables.
    pub fn dimension(&self) -> usize {
        self.lower.len()
    }

    /// The lower bounds.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// The upper bounds.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Whether every bound is finite (both sides of every variable).
    pub fn is_finite(&self) -> bool {
        self.lower.iter().chain(&self.upper).all(|b| b.is_finite())
    }

    /// Whether variable `i` has at least one finite bound.
    pub fn is_bounded(&self, i: usize) -> bool {
        self.lower[i].is_finite() || self.upper[i].is_finite()
    }

    /// Whether `x` lies in the box (bounds included).
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dimension()
            && x.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(&v, (&lo, &hi))| lo <= v && v <= hi)
    }

    /// Projects `x` onto the box in place (each coordinate clamped).
    pub fn clamp(&self, x: &mut [f64]) {
        for (v, (&lo, &hi)) in x.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *v = v.clamp(lo, hi);
        }
    }

    /// The projection of `x` onto the box.
    pub fn clamped(&self, x: &[f64]) -> Vec<f64> {
        let mut y = x.to_vec();
        self.clamp(&mut y);
        y
    }
}

/// An invalid optimiser configuration.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A vector has the wrong number of entries.
    #[error("{what} has {found} entries, expected {expected}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// The number of entries required.
        expected: usize,
        /// The number of entries given.
        found: usize,
    },
    /// A value is out of its allowed range.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// Which setting.
        what: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

impl ConfigError {
    pub(crate) fn invalid(what: &'static str, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            what,
            reason: reason.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_and_projection() {
        assert!(Bounds::new(vec![0.0], vec![1.0, 2.0]).is_err());
        assert!(Bounds::new(vec![], vec![]).is_err());
        assert!(Bounds::new(vec![1.0], vec![0.0]).is_err());
        assert!(Bounds::new(vec![f64::NAN], vec![0.0]).is_err());
        assert!(Bounds::new(vec![f64::INFINITY], vec![f64::INFINITY]).is_err());
        // Deserialisation bypasses `new`; `validate` catches what it let in.
        let inverted: Bounds =
            serde_json::from_str(r#"{"lower":["1"],"upper":["0"]}"#).unwrap();
        assert!(inverted.validate().is_err());
        let short: Bounds =
            serde_json::from_str(r#"{"lower":["0","0"],"upper":["1"]}"#).unwrap();
        assert!(short.validate().is_err());
        let b = Bounds::new(vec![0.0, f64::NEG_INFINITY], vec![f64::INFINITY, 1.0]).unwrap();
        assert!(!b.is_finite());
        assert!(b.is_bounded(0) && b.is_bounded(1));
        assert_eq!(b.clamped(&[-1.0, 5.0]), vec![0.0, 1.0]);
        assert_eq!(b.clamped(&[3.0, -5.0]), vec![3.0, -5.0]);
        assert!(b.contains(&[0.0, 1.0]));
        assert!(!b.contains(&[-0.1, 0.0]));
        let json = serde_json::to_string(&b).unwrap();
        assert_eq!(serde_json::from_str::<Bounds>(&json).unwrap(), b);
    }
}
