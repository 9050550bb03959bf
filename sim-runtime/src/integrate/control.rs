//! The step-size bookkeeping that the adaptive integrators (DOPRI5 and
//! ROS34PW2) share, as Hairer's codes do it: the step budget, a step too
//! small to move `t`, the last step cut to end at `t_end`, the limits on the
//! step after an accepted one, and the retries after a non-finite stage.
//! Each method keeps its own error estimate and step-size formula.

use super::system::{IntegrationError, Quantity, Stats, UROUND};

/// Attempts in a row with non-finite stages before an integration gives up.
const MAX_NONFINITE_RETRIES: usize = 10;

/// Step-control state of one adaptive integration.
#[derive(Clone, Debug, Default)]
pub(super) struct StepControl {
    /// +1 integrating forward in time, -1 backward.
    pub(super) posneg: f64,
    /// Largest step magnitude.
    pub(super) hmax: f64,
    /// Whether the last attempt was rejected.
    pub(super) reject: bool,
    /// Attempts so far.
    nstep: usize,
    /// Non-finite attempts in a row.
    nonfinite_streak: usize,
    /// The last non-finite stage, reported if the step then underflows.
    pending_nonfinite: Option<(f64, usize, Quantity)>,
}

impl StepControl {
    /// Ready for an integration from `t0` to `t_end` with steps of at most
    /// `max_step` (default: the whole interval).
    pub(super) fn start(&mut self, t0: f64, t_end: f64, max_step: Option<f64>) {
        *self = StepControl {
            posneg: if t_end >= t0 { 1.0 } else { -1.0 },
            hmax: max_step.unwrap_or(t_end - t0).abs(),
            ..StepControl::default()
        };
    }

    /// Before an attempt from `t` with step `h`: fails past `max_steps`
    /// attempts or when `h` no longer moves `t` (naming a pending non-finite
    /// stage as the cause when there is one); cuts `h` to end at `t_end` when
    /// it would nearly reach it. Returns whether this attempt ends at `t_end`.
    pub(super) fn begin_attempt(&mut self, t: f64, h: &mut f64, t_end: f64, max_steps: usize) -> Result<bool, IntegrationError> {
        if self.nstep > max_steps {
            return Err(IntegrationError::TooManySteps { t, max_steps });
        }
        if 0.1 * h.abs() <= t.abs() * UROUND || *h == 0.0 || !h.is_finite() {
            if let Some((t, index, quantity)) = self.pending_nonfinite {
                return Err(IntegrationError::NonFinite { t, index, quantity });
            }
            return Err(IntegrationError::StepSizeUnderflow { t, h: *h });
        }
        let mut last = false;
        if (t + 1.01 * *h - t_end) * self.posneg > 0.0 {
            *h = t_end - t;
            last = true;
        }
        self.nstep += 1;
        Ok(last)
    }

    /// An attempt met a non-finite value at `(t, index, quantity)`: counts a
    /// rejection and quarters `h`, or gives up after
    /// [`MAX_NONFINITE_RETRIES`] such attempts in a row.
    pub(super) fn nonfinite(&mut self, h: &mut f64, stats: &mut Stats, t: f64, index: usize, quantity: Quantity) -> Result<(), IntegrationError> {
        stats.rejected += 1;
        self.nonfinite_streak += 1;
        self.pending_nonfinite = Some((t, index, quantity));
        if self.nonfinite_streak > MAX_NONFINITE_RETRIES {
            return Err(IntegrationError::NonFinite { t, index, quantity });
        }
        self.reject = true;
        *h *= 0.25;
        Ok(())
    }

    /// A step was accepted: the non-finite streak is over.
    pub(super) fn clear_nonfinite(&mut self) {
        self.nonfinite_streak = 0;
        self.pending_nonfinite = None;
    }

    /// The step to try after accepting one of size `h` whose formula proposes
    /// `hnew`: at most `hmax`, and after a rejection no larger than `h`.
    pub(super) fn next_step(&mut self, h: f64, mut hnew: f64) -> f64 {
        if hnew.abs() > self.hmax {
            hnew = self.posneg * self.hmax;
        }
        if self.reject {
            hnew = self.posneg * hnew.abs().min(h.abs());
        }
        self.reject = false;
        hnew
    }
}
