//! Vectors as sums over frame bases, dyadics as matrices in one frame, and the
//! direction cosines that relate frames.
//!
//! A vector keeps each part in the basis it was written in (`U2*TILT3> +
//! U3*INTAB1>` stays two terms); frames are only related when an operation
//! needs it, and then through their lowest common ancestor in the frame tree,
//! so that `C·D` between neighbouring frames costs one rotation, not a trip
//! through N.

use crate::expr::{Arena, ExprId};
use model_dsl::model::FrameId;
use rustc_hash::FxHashMap;

/// A 3×3 matrix of expressions.
pub type Mat3 = [[ExprId; 3]; 3];

/// A vector: `Σ (frame, components)`, one term per frame, sorted by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vector {
    /// The parts.
    pub terms: Vec<(FrameId, [ExprId; 3])>,
}

impl Vector {
    /// The zero vector.
    pub fn zero() -> Vector {
        Vector::default()
    }

    /// `components` in `frame`'s basis.
    pub fn new(a: &Arena, frame: FrameId, components: [ExprId; 3]) -> Vector {
        let mut v = Vector { terms: vec![(frame, components)] };
        v.prune(a);
        v
    }

    /// Basis vector `axis` (0-based) of `frame`.
    pub fn basis(a: &Arena, frame: FrameId, axis: usize) -> Vector {
        let mut c = [a.zero(); 3];
        c[axis] = a.one();
        Vector { terms: vec![(frame, c)] }
    }

    /// Whether structurally zero.
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    fn prune(&mut self, a: &Arena) {
        self.terms.retain(|(_, c)| c.iter().any(|&x| !a.is_zero(x)));
    }

    /// `self + o`.
    pub fn add(&self, a: &mut Arena, o: &Vector) -> Vector {
        let mut out = self.terms.clone();
        for (f, c) in &o.terms {
            match out.iter_mut().find(|(g, _)| g == f) {
                Some((_, d)) => {
                    for k in 0..3 {
                        d[k] = a.add(d[k], c[k]);
                    }
                }
                None => out.push((*f, *c)),
            }
        }
        out.sort_by_key(|(f, _)| *f);
        let mut v = Vector { terms: out };
        v.prune(a);
        v
    }

    /// `self - o`.
    pub fn sub(&self, a: &mut Arena, o: &Vector) -> Vector {
        let m1 = a.num_neg_one();
        let n = o.scale(a, m1);
        self.add(a, &n)
    }

    /// `s · self`.
    pub fn scale(&self, a: &mut Arena, s: ExprId) -> Vector {
        self.map(a, |a, x| a.mul(s, x))
    }

    /// Applies `f` to every component.
    pub fn map(&self, a: &mut Arena, mut f: impl FnMut(&mut Arena, ExprId) -> ExprId) -> Vector {
        let terms = self.terms.iter().map(|(fr, c)| (*fr, [f(a, c[0]), f(a, c[1]), f(a, c[2])])).collect();
        let mut v = Vector { terms };
        v.prune(a);
        v
    }
}

impl Arena {
    /// The number -1.
    pub fn num_neg_one(&mut self) -> ExprId {
        self.num(-1.0)
    }
}

/// A dyadic as a matrix in one frame's basis: `Σ m[i][j] fᵢ fⱼ`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dyadic {
    /// The basis.
    pub frame: FrameId,
    /// Components.
    pub m: Mat3,
}

/// The frame tree with direction cosines.
pub struct Frames {
    parent: Vec<Option<FrameId>>,
    depth: Vec<usize>,
    /// `C_parent_child[i][j] = parentᵢ · childⱼ`.
    to_parent: Vec<Mat3>,
    cache: FxHashMap<(FrameId, FrameId), Mat3>,
}

impl Frames {
    /// A tree from each frame's parent and direction cosines relative to it.
    pub fn new(parent: Vec<Option<FrameId>>, to_parent: Vec<Mat3>) -> Frames {
        let n = parent.len();
        let mut depth = vec![usize::MAX; n];
        fn d(i: usize, parent: &[Option<FrameId>], depth: &mut [usize], guard: usize) -> usize {
            if depth[i] != usize::MAX {
                return depth[i];
            }
            let v = match parent[i] {
                Some(p) if guard < parent.len() => d(p.index(), parent, depth, guard + 1) + 1,
                _ => 0,
            };
            depth[i] = v;
            v
        }
        for i in 0..n {
            d(i, &parent, &mut depth, 0);
        }
        Frames { parent, depth, to_parent, cache: FxHashMap::default() }
    }

    /// The parent of a frame.
    pub fn parent(&self, f: FrameId) -> Option<FrameId> {
        self.parent[f.index()]
    }

    fn lca(&self, mut a: FrameId, mut b: FrameId) -> FrameId {
        while self.depth[a.index()] > self.depth[b.index()] {
            a = self.parent[a.index()].expect("depth > 0 has a parent");
        }
        while self.depth[b.index()] > self.depth[a.index()] {
            b = self.parent[b.index()].expect("depth > 0 has a parent");
        }
        while a != b {
            a = self.parent[a.index()].expect("frames share a root");
            b = self.parent[b.index()].expect("frames share a root");
        }
        a
    }

    /// `C_a_b[i][j] = aᵢ · bⱼ`.
    pub fn dcm(&mut self, ar: &mut Arena, a: FrameId, b: FrameId) -> Mat3 {
        if a == b {
            return identity(ar);
        }
        if let Some(m) = self.cache.get(&(a, b)) {
            return *m;
        }
        let l = self.lca(a, b);
        let m = if l == a {
            // a is an ancestor of b: C_a_b = C_a_parent(b) · C_parent(b)_b.
            let p = self.parent[b.index()].expect("b is below a");
            let up = self.dcm(ar, a, p);
            let tp = self.to_parent[b.index()];
            matmul(ar, &up, &tp)
        } else if l == b {
            let m = self.dcm(ar, b, a);
            transpose(&m)
        } else {
            let la = self.dcm(ar, l, a);
            let lb = self.dcm(ar, l, b);
            matmul(ar, &transpose(&la), &lb)
        };
        self.cache.insert((a, b), m);
        m
    }

    /// Components of `v` in `frame`'s basis.
    pub fn express(&mut self, ar: &mut Arena, v: &Vector, frame: FrameId) -> [ExprId; 3] {
        let mut out = [ar.zero(); 3];
        for (f, c) in &v.terms {
            let x = if *f == frame { *c } else { let m = self.dcm(ar, frame, *f); matvec(ar, &m, c) };
            for k in 0..3 {
                out[k] = ar.add(out[k], x[k]);
            }
        }
        out
    }

    /// `u · v`. With parts in several frames, each part is expressed once in
    /// the basis that needs the fewest conversions (instead of converting
    /// every pair of parts).
    pub fn dot(&mut self, ar: &mut Arena, u: &Vector, v: &Vector) -> ExprId {
        if u.terms.len() + v.terms.len() > 3 {
            let frames: Vec<FrameId> = u.terms.iter().chain(&v.terms).map(|(f, _)| *f).collect();
            let cost = |target: FrameId| -> usize {
                u.terms
                    .iter()
                    .chain(&v.terms)
                    .filter(|(f, _)| *f != target)
                    .map(|(_, c)| c.iter().filter(|&&x| !ar.is_zero(x)).count())
                    .sum()
            };
            let best = frames.iter().copied().min_by_key(|&f| (cost(f), f)).expect("non-empty");
            let a = self.express(ar, u, best);
            let b = self.express(ar, v, best);
            let p: Vec<ExprId> = (0..3).map(|k| ar.mul(a[k], b[k])).collect();
            return ar.sum(p);
        }
        let mut parts = Vec::new();
        for (fu, cu) in &u.terms {
            for (fv, cv) in &v.terms {
                let cv = if fu == fv { *cv } else { let m = self.dcm(ar, *fu, *fv); matvec(ar, &m, cv) };
                for k in 0..3 {
                    let p = ar.mul(cu[k], cv[k]);
                    if !ar.is_zero(p) {
                        parts.push(p);
                    }
                }
            }
        }
        ar.sum(parts)
    }

    /// `u × v`; each pair of parts is crossed in the basis of the denser one.
    pub fn cross(&mut self, ar: &mut Arena, u: &Vector, v: &Vector) -> Vector {
        let mut out = Vector::zero();
        for (fu, cu) in &u.terms {
            for (fv, cv) in &v.terms {
                let nnz = |c: &[ExprId; 3], ar: &Arena| c.iter().filter(|&&x| !ar.is_zero(x)).count();
                let (frame, a, b) = if fu == fv {
                    (*fu, *cu, *cv)
                } else if nnz(cu, ar) < nnz(cv, ar) {
                    let m = self.dcm(ar, *fv, *fu);
                    (*fv, matvec(ar, &m, cu), *cv)
                } else {
                    let m = self.dcm(ar, *fu, *fv);
                    (*fu, *cu, matvec(ar, &m, cv))
                };
                let c = cross3(ar, &a, &b);
                let part = Vector::new(ar, frame, c);
                out = out.add(ar, &part);
            }
        }
        out
    }

    /// `D` expressed in `frame`: `C_frame_D · m · C_D_frame`.
    pub fn dyadic_in(&mut self, ar: &mut Arena, d: &Dyadic, frame: FrameId) -> Mat3 {
        if d.frame == frame {
            return d.m;
        }
        let c = self.dcm(ar, frame, d.frame);
        let t = matmul(ar, &c, &d.m);
        matmul(ar, &t, &transpose(&c))
    }

    /// `D · v`.
    pub fn dyadic_dot(&mut self, ar: &mut Arena, d: &Dyadic, v: &Vector) -> Vector {
        let x = self.express(ar, v, d.frame);
        let y = matvec(ar, &d.m, &x);
        Vector::new(ar, d.frame, y)
    }

    /// `D1 + D2` in `D1`'s frame.
    pub fn dyadic_add(&mut self, ar: &mut Arena, a: &Dyadic, b: &Dyadic) -> Dyadic {
        let bm = self.dyadic_in(ar, b, a.frame);
        let mut m = a.m;
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = ar.add(m[i][j], bm[i][j]);
            }
        }
        Dyadic { frame: a.frame, m }
    }
}

/// The identity matrix.
pub fn identity(ar: &Arena) -> Mat3 {
    let (z, o) = (ar.zero(), ar.one());
    [[o, z, z], [z, o, z], [z, z, o]]
}

/// Transpose.
pub fn transpose(m: &Mat3) -> Mat3 {
    [[m[0][0], m[1][0], m[2][0]], [m[0][1], m[1][1], m[2][1]], [m[0][2], m[1][2], m[2][2]]]
}

/// `a · b`.
pub fn matmul(ar: &mut Arena, a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[ar.zero(); 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut parts = Vec::with_capacity(3);
            for k in 0..3 {
                let p = ar.mul(a[i][k], b[k][j]);
                if !ar.is_zero(p) {
                    parts.push(p);
                }
            }
            out[i][j] = ar.sum(parts);
        }
    }
    out
}

/// `m · v`.
pub fn matvec(ar: &mut Arena, m: &Mat3, v: &[ExprId; 3]) -> [ExprId; 3] {
    let mut out = [ar.zero(); 3];
    for i in 0..3 {
        let mut parts = Vec::with_capacity(3);
        for k in 0..3 {
            let p = ar.mul(m[i][k], v[k]);
            if !ar.is_zero(p) {
                parts.push(p);
            }
        }
        out[i] = ar.sum(parts);
    }
    out
}

/// `a × b` in one basis.
pub fn cross3(ar: &mut Arena, a: &[ExprId; 3], b: &[ExprId; 3]) -> [ExprId; 3] {
    let mut c = [ar.zero(); 3];
    for (i, (j, k)) in [(1, 2), (2, 0), (0, 1)].into_iter().enumerate() {
        let p = ar.mul(a[j], b[k]);
        let q = ar.mul(a[k], b[j]);
        c[i] = ar.sub(p, q);
    }
    c
}

/// Direction cosines of a right-handed rotation by `angle` about basis axis
/// `k`: `C_parent_child`.
pub fn axis_rotation(ar: &mut Arena, k: usize, angle: ExprId) -> Mat3 {
    let c = ar.cos(angle);
    let s = ar.sin(angle);
    let ns = ar.neg(s);
    let (z, o) = (ar.zero(), ar.one());
    match k {
        0 => [[o, z, z], [z, c, ns], [z, s, c]],
        1 => [[c, z, s], [z, o, z], [ns, z, c]],
        _ => [[c, ns, z], [s, c, z], [z, z, o]],
    }
}

/// Rodrigues' formula for a unit axis `n` (parent components):
/// `C = cos·I + (1 - cos)·n nᵀ + sin·[n]×`.
pub fn rodrigues(ar: &mut Arena, n: &[ExprId; 3], angle: ExprId) -> Mat3 {
    let c = ar.cos(angle);
    let s = ar.sin(angle);
    let one = ar.one();
    let omc = ar.sub(one, c);
    let mut m = [[ar.zero(); 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let nn = ar.mul(n[i], n[j]);
            let t = ar.mul(omc, nn);
            m[i][j] = if i == j { ar.add(c, t) } else { t };
        }
    }
    // [n]×: (1,2) = -n3, (1,3) = n2, (2,1) = n3, (2,3) = -n1, (3,1) = -n2, (3,2) = n1
    for (i, j, k, sign) in [(0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0)] {
        let sn = ar.mul(s, n[k]);
        let t = ar.scale(sign, sn);
        m[i][j] = ar.add(m[i][j], t);
    }
    m
}
