//! Eigendecomposition of small symmetric matrices by the cyclic Jacobi
//! method, for the covariance matrix of CMA-ES.
//!
//! The controls number 4 to 8, so an O(n³)-per-sweep Jacobi solver is cheap
//! enough to run every generation, is unconditionally stable for symmetric
//! matrices, gives orthonormal eigenvectors to working precision, and needs
//! no linear-algebra dependency. It is deterministic (a fixed sequence of
//! floating-point operations), which the reproducibility of the optimisers
//! relies on.

/// Eigenvalues and eigenvectors of the symmetric `n`×`n` matrix `a` (row
/// major; only its upper triangle is read, the lower one is taken to mirror
/// it).
///
/// Returns `(values, vectors)` where `vectors` is row major with the
/// eigenvectors in its columns: `vectors[i * n + k]` is component `i` of the
/// eigenvector of `values[k]`. The eigenvalues are not sorted.
pub(crate) fn symmetric_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    assert_eq!(a.len(), n * n, "matrix must be n×n");
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            m[i * n + j] = a[i * n + j];
            m[j * n + i] = a[i * n + j];
        }
    }
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for sweep in 0..100 {
        let mut off = 0.0;
        for p in 0..n {
            for q in p + 1..n {
                off += m[p * n + q].abs();
            }
        }
        if off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = m[p * n + q];
                if apq == 0.0 {
                    continue;
                }
                let app = m[p * n + p];
                let aqq = m[q * n + q];
                // After a few sweeps an element negligible against both
                // diagonal entries is set to zero (Numerical Recipes' rule),
                // which makes the iteration terminate exactly.
                let g = 100.0 * apq.abs();
                if sweep > 3 && app.abs() + g == app.abs() && aqq.abs() + g == aqq.abs() {
                    m[p * n + q] = 0.0;
                    m[q * n + p] = 0.0;
                    continue;
                }
                let theta = (aqq - app) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // m <- Jᵀ m J with J the rotation in the (p, q) plane.
                for k in 0..n {
                    let mkp = m[k * n + p];
                    let mkq = m[k * n + q];
                    m[k * n + p] = c * mkp - s * mkq;
                    m[k * n + q] = s * mkp + c * mkq;
                }
                for k in 0..n {
                    let mpk = m[p * n + k];
                    let mqk = m[q * n + k];
                    m[p * n + k] = c * mpk - s * mqk;
                    m[q * n + k] = s * mpk + c * mqk;
                }
                m[p * n + q] = 0.0;
                m[q * n + p] = 0.0;
                for k in 0..n {
                    let vkp = v[k * n + p];
                    let vkq = v[k * n + q];
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let values = (0..n).map(|i| m[i * n + i]).collect();
    (values, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::random::{standard_normals, stream};

    fn check(a: &[f64], n: usize) {
        let (values, vectors) = symmetric_eigen(a, n);
        let scale = a.iter().map(|x| x.abs()).fold(0.0, f64::max).max(1e-300);
        for k in 0..n {
            for i in 0..n {
                let av: f64 = (0..n).map(|j| a[i * n + j] * vectors[j * n + k]).sum();
                assert!(
                    (av - values[k] * vectors[i * n + k]).abs() <= 1e-12 * scale,
                    "A v != λ v for k={k}"
                );
            }
            for l in 0..n {
                let dot: f64 = (0..n)
                    .map(|i| vectors[i * n + k] * vectors[i * n + l])
                    .sum();
                let expected = if k == l { 1.0 } else { 0.0 };
                assert!((dot - expected).abs() < 1e-13, "not orthonormal");
            }
        }
    }

    #[test]
    fn random_symmetric_matrices() {
        for n in 1..=10 {
            for seed in 0..20 {
                let g = standard_normals(&mut stream(seed, n as u64, 0, 0), n * n);
                let mut a = vec![0.0; n * n];
                for i in 0..n {
                    for j in 0..n {
                        a[i * n + j] = g[i * n + j] + g[j * n + i];
                    }
                }
                check(&a, n);
            }
        }
    }

    #[test]
    fn special_matrices() {
        check(&[2.0, 0.0, 0.0, 3.0], 2);
        check(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 3);
        check(&[0.0; 16], 4);
        // Ill-conditioned covariance-like matrix.
        let d = [1e-7, 1.0, 1e7];
        let (_, q) = symmetric_eigen(&[2.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 1.0], 3);
        let mut a = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                a[i * 3 + j] = (0..3).map(|k| q[i * 3 + k] * d[k] * q[j * 3 + k]).sum();
            }
        }
        check(&a, 3);
        let (mut values, _) = symmetric_eigen(&a, 3);
        values.sort_by(f64::total_cmp);
        for (v, e) in values.iter().zip(d) {
            assert!((v - e).abs() <= 1e-8 * e.max(1.0), "{v} vs {e}");
        }
    }
}
