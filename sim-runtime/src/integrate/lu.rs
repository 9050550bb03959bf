//! A small dense LU factorisation with partial pivoting, written for the
//! iteration matrix `(1/(γh)) I − J` of the Rosenbrock integrator.
//!
//! It works in place on a row-major `n × n` buffer owned by the struct, so
//! that factorising and solving inside the step loop never allocates. It is
//! meant for the state sizes of the golf models (n ≤ ~64), where an
//! `O(n³/3)` factorisation per step is negligible next to the model's
//! right-hand side.

/// The matrix was found singular (a zero or non-finite pivot).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Singular;

/// In-place dense LU decomposition `P A = L U` (Doolittle, partial pivoting).
#[derive(Debug, Clone)]
pub(crate) struct DenseLu {
    n: usize,
    a: Vec<f64>,
    piv: Vec<usize>,
}

impl DenseLu {
    /// Workspace for an `n × n` matrix.
    pub(crate) fn new(n: usize) -> Self {
        Self {
            n,
            a: vec![0.0; n * n],
            piv: vec![0; n],
        }
    }

    /// The row-major matrix buffer, to be filled before [`DenseLu::factor`].
    pub(crate) fn matrix_mut(&mut self) -> &mut [f64] {
        &mut self.a
    }

    /// Factorises the matrix in place. On `Err(Singular)` the buffer is left
    /// partially eliminated and must be refilled.
    pub(crate) fn factor(&mut self) -> Result<(), Singular> {
        let n = self.n;
        let a = &mut self.a;
        for k in 0..n {
            // Pivot search in column k.
            let mut p = k;
            let mut pmax = a[k * n + k].abs();
            for i in (k + 1)..n {
                let v = a[i * n + k].abs();
                if v > pmax {
                    pmax = v;
                    p = i;
                }
            }
            self.piv[k] = p;
            if pmax == 0.0 || !pmax.is_finite() {
                return Err(Singular);
            }
            if p != k {
                for j in 0..n {
                    a.swap(k * n + j, p * n + j);
                }
            }
            let pivot = a[k * n + k];
            for i in (k + 1)..n {
                let l = a[i * n + k] / pivot;
                a[i * n + k] = l;
                if l != 0.0 {
                    for j in (k + 1)..n {
                        a[i * n + j] -= l * a[k * n + j];
                    }
                }
            }
        }
        Ok(())
    }

    /// Solves `A x = b` in place (`b` becomes `x`) with the factors.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        let n = self.n;
        let a = &self.a;
        for k in 0..n {
            let p = self.piv[k];
            if p != k {
                b.swap(k, p);
            }
        }
        for i in 0..n {
            let mut s = b[i];
            for j in 0..i {
                s -= a[i * n + j] * b[j];
            }
            b[i] = s;
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for j in (i + 1)..n {
                s -= a[i * n + j] * b[j];
            }
            b[i] = s / a[i * n + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn needs_pivoting() {
        let mut lu = DenseLu::new(3);
        lu.matrix_mut()
            .copy_from_slice(&[0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 0.0]);
        lu.factor().unwrap();
        // A x = b with x = (1, 2, 3): b = (7, 6, 4)
        let mut b = [7.0, 6.0, 4.0];
        lu.solve(&mut b);
        for (x, e) in b.iter().zip([1.0, 2.0, 3.0]) {
            assert!((x - e).abs() < 1e-14);
        }
    }

    #[test]
    fn singular_is_reported() {
        let mut lu = DenseLu::new(2);
        lu.matrix_mut().copy_from_slice(&[1.0, 2.0, 2.0, 4.0]);
        assert_eq!(lu.factor(), Err(Singular));
    }

    proptest! {
        #[test]
        fn solves_diagonally_dominant(n in 1usize..12, seed in proptest::collection::vec(-1.0f64..1.0, 144 + 12)) {
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = seed[i * 12 + j];
                }
                a[i * n + i] += 2.0 * n as f64 * if seed[i] >= 0.0 { 1.0 } else { -1.0 };
            }
            let x: Vec<f64> = (0..n).map(|i| seed[144 + i]).collect();
            let mut b = vec![0.0; n];
            for i in 0..n {
                for j in 0..n {
                    b[i] += a[i * n + j] * x[j];
                }
            }
            let mut lu = DenseLu::new(n);
            lu.matrix_mut().copy_from_slice(&a);
            lu.factor().unwrap();
            lu.solve(&mut b);
            for i in 0..n {
                prop_assert!((b[i] - x[i]).abs() < 1e-12);
            }
        }
    }
}
