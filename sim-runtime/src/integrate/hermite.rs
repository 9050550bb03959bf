//! Cubic Hermite interpolation on one step, the dense output used by the
//! Kutta–Merson and ROS34PW2 integrators.
//!
//! Given the states `y0`, `y1` and derivatives `f0`, `f1` at the two ends of
//! a step `[t0, t0 + h]`, the interpolant is, with `θ = (t − t0)/h`,
//!
//! ```text
//! u(θ) = h00(θ) y0 + h10(θ) h f0 + h01(θ) y1 + h11(θ) h f1,
//! h00 = 2θ³ − 3θ² + 1,  h10 = θ³ − 2θ² + θ,  h01 = −2θ³ + 3θ²,  h11 = θ³ − θ².
//! ```
//!
//! It reproduces `y0` and `y1` exactly at `θ = 0` and `θ = 1` (the basis
//! values are exact there in floating point) and is exact for cubic
//! polynomials; its interpolation error is `O(h⁴)`. It needs no extra
//! right-hand-side evaluations when the end derivative is reused as the
//! next step's start derivative.

/// Evaluates the cubic Hermite interpolant at `t` into `out`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hermite(
    t0: f64,
    h: f64,
    y0: &[f64],
    f0: &[f64],
    y1: &[f64],
    f1: &[f64],
    t: f64,
    out: &mut [f64],
) {
    if h == 0.0 {
        for (o, b) in out.iter_mut().zip(y1) {
            *o = *b;
        }
        return;
    }
    let th = (t - t0) / h;
    let th2 = th * th;
    let th3 = th2 * th;
    let h00 = 2.0 * th3 - 3.0 * th2 + 1.0;
    let h10 = (th3 - 2.0 * th2 + th) * h;
    let h01 = -2.0 * th3 + 3.0 * th2;
    let h11 = (th3 - th2) * h;
    for ((((o, a), fa), b), fb) in out.iter_mut().zip(y0).zip(f0).zip(y1).zip(f1) {
        *o = h00 * a + h10 * fa + h01 * b + h11 * fb;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_for_cubics_and_endpoints() {
        // p(t) = 1 - 2t + 0.5t^2 + 3t^3 on [0.3, 0.8]
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t + 3.0 * t * t * t;
        let dp = |t: f64| -2.0 + t + 9.0 * t * t;
        let (t0, t1) = (0.3, 0.8);
        let h = t1 - t0;
        let mut out = [0.0];
        for k in 0..=10 {
            let t = t0 + h * k as f64 / 10.0;
            hermite(t0, h, &[p(t0)], &[dp(t0)], &[p(t1)], &[dp(t1)], t, &mut out);
            assert!((out[0] - p(t)).abs() < 1e-14, "t={t}");
        }
        hermite(
            t0,
            h,
            &[p(t0)],
            &[dp(t0)],
            &[p(t1)],
            &[dp(t1)],
            t0,
            &mut out,
        );
        assert_eq!(out[0], p(t0));
        hermite(
            t0,
            h,
            &[p(t0)],
            &[dp(t0)],
            &[p(t1)],
            &[dp(t1)],
            t0 + h,
            &mut out,
        );
        assert_eq!(out[0], p(t1));
    }
}
