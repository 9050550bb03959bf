//! Straight-line programs: a list of bindings (`Temp(k) = expr`) and outputs.
//!
//! The symbolic equations end in linear algebra (a Cholesky factorization of
//! the mass matrix, a small solve for the holding torques and the reactions).
//! That algebra is written here once, as expressions over *temporaries*, so
//! that both back ends (interpreter and emitted Rust) run exactly the same
//! operations in the same order and agree to the last bit. Temporaries also
//! stop the canonical-sum flattening from re-adding a shared sum inside every
//! expression that uses it.

use crate::expr::{Arena, ExprId, F1, Node, Sym};

/// A straight-line program.
#[derive(Clone, Debug, Default)]
pub struct Program {
    /// `bindings[k]` defines `Temp(k)`; it may use earlier temporaries.
    pub bindings: Vec<ExprId>,
    /// The results, over inputs and temporaries.
    pub outputs: Vec<ExprId>,
}

/// Builds a [`Program`] over an arena.
pub struct Builder<'a> {
    /// The arena.
    pub ar: &'a mut Arena,
    /// Bindings so far.
    pub bindings: Vec<ExprId>,
}

impl<'a> Builder<'a> {
    /// A builder continuing `bindings`.
    pub fn new(ar: &'a mut Arena, bindings: Vec<ExprId>) -> Builder<'a> {
        Builder { ar, bindings }
    }

    /// Binds `e` to a fresh temporary (numbers and symbols stay as they are).
    pub fn bind(&mut self, e: ExprId) -> ExprId {
        match self.ar.node(e) {
            Node::Num(_) | Node::Sym(_) => e,
            _ => {
                let k = self.bindings.len() as u32;
                self.bindings.push(e);
                self.ar.sym(Sym::Temp(k))
            }
        }
    }

    /// `Σ a[i]·b[i]`, skipping structural zeros.
    fn dot(&mut self, a: &[ExprId], b: &[ExprId]) -> ExprId {
        let mut parts = Vec::with_capacity(a.len());
        for (&x, &y) in a.iter().zip(b) {
            let p = self.ar.mul(x, y);
            if !self.ar.is_zero(p) {
                parts.push(p);
            }
        }
        self.ar.sum(parts)
    }

    /// Cholesky factor of a symmetric positive definite matrix (lower triangle
    /// read) and the reciprocals of its diagonal: `M = L Lᵀ`.
    pub fn cholesky(&mut self, m: &[Vec<ExprId>]) -> (Vec<Vec<ExprId>>, Vec<ExprId>) {
        let n = m.len();
        let z = self.ar.zero();
        let mut l = vec![vec![z; n]; n];
        let mut inv = vec![z; n];
        for j in 0..n {
            let lj: Vec<ExprId> = l[j][..j].to_vec();
            let s = self.dot(&lj, &lj);
            let d = self.ar.sub(m[j][j], s);
            let d = self.ar.sqrt(d);
            l[j][j] = self.bind(d);
            let r = self.ar.powi(l[j][j], -1);
            inv[j] = self.bind(r);
            for i in j + 1..n {
                let li: Vec<ExprId> = l[i][..j].to_vec();
                let s = self.dot(&li, &lj);
                let num = self.ar.sub(m[i][j], s);
                let v = self.ar.mul(num, inv[j]);
                l[i][j] = self.bind(v);
            }
        }
        (l, inv)
    }

    /// Solves `L Lᵀ x = b` with the factor from [`Builder::cholesky`].
    pub fn cholesky_solve(&mut self, l: &[Vec<ExprId>], inv: &[ExprId], b: &[ExprId]) -> Vec<ExprId> {
        let n = l.len();
        let z = self.ar.zero();
        let mut y = vec![z; n];
        for i in 0..n {
            let s = self.dot(&l[i][..i], &y[..i]);
            let num = self.ar.sub(b[i], s);
            let v = self.ar.mul(num, inv[i]);
            y[i] = self.bind(v);
        }
        let mut x = vec![z; n];
        for i in (0..n).rev() {
            let col: Vec<ExprId> = (i + 1..n).map(|k| l[k][i]).collect();
            let s = self.dot(&col, &x[i + 1..]);
            let num = self.ar.sub(y[i], s);
            let v = self.ar.mul(num, inv[i]);
            x[i] = self.bind(v);
        }
        x
    }

    /// Solves the square system `A X = B` (columns of `B`) by Householder QR,
    /// which needs no pivoting to be stable for any nonsingular `A`.
    pub fn qr_solve(&mut self, a: &[Vec<ExprId>], b: &[Vec<ExprId>]) -> Vec<Vec<ExprId>> {
        let m = a.len();
        let mut a: Vec<Vec<ExprId>> = a.to_vec();
        let mut b: Vec<Vec<ExprId>> = b.to_vec(); // b[col][row]
        for k in 0..m {
            let col: Vec<ExprId> = (k..m).map(|i| a[i][k]).collect();
            if col[1..].iter().all(|&x| self.ar.is_zero(x)) {
                continue; // already triangular in this column
            }
            let nn = self.dot(&col, &col);
            let norm = self.ar.sqrt(nn);
            let norm = self.bind(norm);
            // s = sign(a_kk), with s = 1 at 0.
            let sg = self.ar.f1(F1::Sign, a[k][k]);
            let asg = self.ar.f1(F1::Abs, sg);
            let one = self.ar.one();
            let t = self.ar.sub(one, asg);
            let s = self.ar.add(sg, t);
            let sn = self.ar.mul(s, norm);
            let alpha = self.ar.neg(sn);
            let alpha = self.bind(alpha);
            let mut v = col.clone();
            let v0 = self.ar.sub(v[0], alpha);
            v[0] = self.bind(v0);
            let vtv = self.dot(&v, &v);
            let two = self.ar.num(2.0);
            let beta = self.ar.div(two, vtv);
            let beta = self.bind(beta);
            let apply = |this: &mut Self, x: &mut [ExprId]| {
                let d = this.dot(&v, x);
                let d = this.ar.mul(beta, d);
                let d = this.bind(d);
                for (xi, vi) in x.iter_mut().zip(&v) {
                    let t = this.ar.mul(d, *vi);
                    let nx = this.ar.sub(*xi, t);
                    *xi = this.bind(nx);
                }
            };
            for j in k + 1..m {
                let mut x: Vec<ExprId> = (k..m).map(|i| a[i][j]).collect();
                apply(self, &mut x);
                for (i, xi) in (k..m).zip(x) {
                    a[i][j] = xi;
                }
            }
            for col in b.iter_mut() {
                let mut x: Vec<ExprId> = col[k..m].to_vec();
                apply(self, &mut x);
                col[k..m].copy_from_slice(&x);
            }
            a[k][k] = alpha;
            for row in a.iter_mut().skip(k + 1) {
                row[k] = self.ar.zero();
            }
        }
        // Back substitution.
        let mut out = Vec::with_capacity(b.len());
        for col in &b {
            let z = self.ar.zero();
            let mut x = vec![z; m];
            for i in (0..m).rev() {
                let s = self.dot(&a[i][i + 1..], &x[i + 1..]);
                let num = self.ar.sub(col[i], s);
                let v = self.ar.div(num, a[i][i]);
                x[i] = self.bind(v);
            }
            out.push(x);
        }
        out
    }
}
