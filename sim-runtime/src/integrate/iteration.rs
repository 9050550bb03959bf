//! The iteration matrix `W = c I − J` (`c = 1/(γh)`) of the Rosenbrock
//! method, factorised once per step attempt and solved once per stage.
//!
//! Mechanical models are second order: their state is `y = [q, u]` and, when
//! the kinematic differential equations do not involve `q` (golfer6: `q̇ = u`),
//! the Jacobian's upper-left block `∂q̇/∂q` is exactly zero. Then
//!
//! ```text
//! W = [ c I    −J_qu     ]      W [x; y] = [a; b]  ⇔  (c I − J_uu − J_uq J_qu / c) y = b + J_uq a / c,
//!     [ −J_uq  c I − J_uu ]                          x = (a + J_qu y) / c,
//! ```
//!
//! a system of half the size: an eighth of the factorisation work. `J_uq J_qu`
//! depends only on the Jacobian, so it is formed once per Jacobian, not per
//! attempt. The structure is detected from the Jacobian itself (an exact zero
//! block), so no model has to declare it; any other Jacobian takes the full
//! `n × n` factorisation.

use super::lu::{DenseLu, Singular};

/// `c I − J`, factorised for repeated solves.
#[derive(Debug, Clone)]
pub(crate) struct IterationMatrix {
    n: usize,
    /// Half the dimension when the reduced form applies, else 0.
    m: usize,
    c: f64,
    /// `J_qu`, `J_uq`, `J_uu` and `J_uq J_qu` (row-major `m × m` each).
    jqu: Vec<f64>,
    juq: Vec<f64>,
    juu: Vec<f64>,
    product: Vec<f64>,
    /// Work vector of length `m`.
    work: Vec<f64>,
    full: DenseLu,
    reduced: DenseLu,
}

impl IterationMatrix {
    /// Workspace for `n` states.
    pub(crate) fn new(n: usize) -> Self {
        let m = n / 2;
        let v = |k: usize| vec![0.0; k];
        Self {
            n,
            m: 0,
            c: 0.0,
            jqu: v(m * m),
            juq: v(m * m),
            juu: v(m * m),
            product: v(m * m),
            work: v(m),
            full: DenseLu::new(n),
            reduced: DenseLu::new(m),
        }
    }

    /// Whether the last [`IterationMatrix::set_jacobian`] found the
    /// second-order structure.
    #[cfg(test)]
    pub(crate) fn is_reduced(&self) -> bool {
        self.m > 0
    }

    /// Takes a new Jacobian (row-major `n × n`); the full form keeps reading
    /// it from `jac` at each [`IterationMatrix::factor`].
    pub(crate) fn set_jacobian(&mut self, jac: &[f64]) {
        let n = self.n;
        let m = n / 2;
        let second_order = n > 0 && n % 2 == 0 && (0..m).all(|i| jac[i * n..i * n + m].iter().all(|&v| v == 0.0));
        if !second_order {
            self.m = 0;
            return;
        }
        self.m = m;
        for i in 0..m {
            for j in 0..m {
                self.jqu[i * m + j] = jac[i * n + m + j];
                self.juq[i * m + j] = jac[(m + i) * n + j];
                self.juu[i * m + j] = jac[(m + i) * n + m + j];
            }
        }
        for i in 0..m {
            for j in 0..m {
                let mut s = 0.0;
                for k in 0..m {
                    s += self.juq[i * m + k] * self.jqu[k * m + j];
                }
                self.product[i * m + j] = s;
            }
        }
    }

    /// Factorises `c I − J` for the Jacobian `jac` given last to
    /// [`IterationMatrix::set_jacobian`].
    pub(crate) fn factor(&mut self, c: f64, jac: &[f64]) -> Result<(), Singular> {
        self.c = c;
        if self.m == 0 {
            let n = self.n;
            let a = self.full.matrix_mut();
            for (aij, jij) in a.iter_mut().zip(jac) {
                *aij = -*jij;
            }
            for i in 0..n {
                a[i * n + i] += c;
            }
            return self.full.factor();
        }
        let m = self.m;
        let inv_c = 1.0 / c;
        let a = self.reduced.matrix_mut();
        for ((aij, juu), p) in a.iter_mut().zip(&self.juu).zip(&self.product) {
            *aij = -juu - p * inv_c;
        }
        for i in 0..m {
            a[i * m + i] += c;
        }
        self.reduced.factor()
    }

    /// Solves `(c I − J) x = b` in place.
    pub(crate) fn solve(&mut self, b: &mut [f64]) {
        if self.m == 0 {
            self.full.solve(b);
            return;
        }
        let m = self.m;
        let inv_c = 1.0 / self.c;
        let (a, rest) = b.split_at_mut(m);
        let y = &mut rest[..m];
        for i in 0..m {
            let s: f64 = self.juq[i * m..(i + 1) * m].iter().zip(a.iter()).map(|(j, x)| j * x).sum();
            y[i] += s * inv_c;
        }
        self.reduced.solve(y);
        for i in 0..m {
            let s: f64 = self.jqu[i * m..(i + 1) * m].iter().zip(y.iter()).map(|(j, x)| j * x).sum();
            self.work[i] = (a[i] + s) * inv_c;
        }
        a.copy_from_slice(&self.work[..m]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn matvec(a: &[f64], x: &[f64]) -> Vec<f64> {
        let n = x.len();
        (0..n).map(|i| (0..n).map(|j| a[i * n + j] * x[j]).sum()).collect()
    }

    proptest! {
        /// The reduced solve gives the same solution as the full one.
        #[test]
        fn reduced_solve_solves_the_full_system(
            m in 1usize..8,
            c in 0.5f64..1e4,
            seed in proptest::collection::vec(-3.0f64..3.0, 3 * 64 + 16),
        ) {
            let n = 2 * m;
            let mut jac = vec![0.0; n * n];
            for i in 0..m {
                for j in 0..m {
                    jac[i * n + m + j] = seed[i * 8 + j] + if i == j { 1.0 } else { 0.0 };
                    jac[(m + i) * n + j] = seed[64 + i * 8 + j];
                    jac[(m + i) * n + m + j] = seed[128 + i * 8 + j];
                }
            }
            let x: Vec<f64> = seed[192..192 + n].to_vec();
            let mut w = jac.iter().map(|v| -v).collect::<Vec<_>>();
            for i in 0..n {
                w[i * n + i] += c;
            }
            let mut b = matvec(&w, &x);
            let mut it = IterationMatrix::new(n);
            it.set_jacobian(&jac);
            prop_assert!(it.is_reduced());
            if it.factor(c, &jac).is_ok() {
                it.solve(&mut b);
                let r = matvec(&w, &b);
                let rhs = matvec(&w, &x);
                let scale = rhs.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                for (ri, bi) in r.iter().zip(&rhs) {
                    prop_assert!((ri - bi).abs() <= 1e-8 * scale, "{r:?} vs {rhs:?}");
                }
            }
        }
    }

    #[test]
    fn a_nonzero_upper_left_block_takes_the_full_form() {
        let jac = [1.0, 0.0, 0.0, 1.0];
        let mut it = IterationMatrix::new(2);
        it.set_jacobian(&jac);
        assert!(!it.is_reduced());
        it.factor(3.0, &jac).unwrap();
        let mut b = [4.0, 6.0];
        it.solve(&mut b);
        assert_eq!(b, [2.0, 3.0]);
    }
}
