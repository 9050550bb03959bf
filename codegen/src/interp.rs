//! The interpreter: evaluates a [`Tape`] without allocating.

use crate::tape::{Op, Tape};

impl Tape {
    /// Registers needed by [`Tape::eval`].
    pub fn scratch_len(&self) -> usize {
        self.ops.len()
    }

    /// Evaluates the tape: `inputs` by slot, `regs` scratch of
    /// [`Tape::scratch_len`], results into `out` (one per output).
    pub fn eval(&self, inputs: &[f64], regs: &mut [f64], out: &mut [f64]) {
        debug_assert!(inputs.len() >= self.n_inputs && regs.len() >= self.ops.len() && out.len() >= self.outputs.len());
        for (i, op) in self.ops.iter().enumerate() {
            let v = match *op {
                Op::Input(s) => inputs[s as usize],
                Op::Const(c) => c,
                Op::Add(a, b) => regs[a as usize] + regs[b as usize],
                Op::Sub(a, b) => regs[a as usize] - regs[b as usize],
                Op::Mul(a, b) => regs[a as usize] * regs[b as usize],
                Op::Div(a, b) => regs[a as usize] / regs[b as usize],
                Op::Neg(a) => -regs[a as usize],
                Op::Powi(a, n) => regs[a as usize].powi(n),
                Op::Pow(a, b) => regs[a as usize].powf(regs[b as usize]),
                Op::F1(f, a) => f.apply(regs[a as usize]),
                Op::Atan2(y, x) => regs[y as usize].atan2(regs[x as usize]),
                Op::Eig3(k, m) => {
                    let x = m.map(|r| regs[r as usize]);
                    model_dsl::sym3_eigenvalues([[x[0], x[3], x[5]], [x[3], x[1], x[4]], [x[5], x[4], x[2]]])[k as usize]
                }
            };
            regs[i] = v;
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r as usize];
        }
    }
}
