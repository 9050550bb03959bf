//! Scratch: prints a straight-line Rust function for a variant's full tape.
use codegen::tape::Op;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let which: usize = std::env::args().nth(2).map_or(0, |s| s.parse().unwrap());
    let full = std::env::args().nth(3).is_some_and(|s| s == "full");
    let c = model_dsl::compile_path(std::path::Path::new(&path)).unwrap();
    let eq = codegen::derive(&c.model).unwrap();
    let t = eq.tapes(which).unwrap();
    let t = if full { t.full } else { t.rhs };
    let mut s = String::new();
    s.push_str(&format!("#[inline(never)] pub fn f(x: &[f64; {}], out: &mut [f64; {}]) {{\n", t.n_inputs, t.outputs.len()));
    for (i, op) in t.ops.iter().enumerate() {
        let e = match *op {
            Op::Input(k) => format!("x[{k}]"),
            Op::Const(c) => format!("{c:?}f64"),
            Op::Add(a, b) => format!("r{a} + r{b}"),
            Op::Sub(a, b) => format!("r{a} - r{b}"),
            Op::Mul(a, b) => format!("r{a} * r{b}"),
            Op::Div(a, b) => format!("r{a} / r{b}"),
            Op::Neg(a) => format!("-r{a}"),
            Op::Powi(a, n) => format!("r{a}.powi({n})"),
            Op::Pow(a, b) => format!("r{a}.powf(r{b})"),
            Op::F1(f, a) => format!("r{a}.{}()", match f { codegen::expr::F1::Log => "ln", codegen::expr::F1::Sign => "signum", other => other.name() }),
            Op::Atan2(a, b) => format!("r{a}.atan2(r{b})"),
            Op::Eig3(..) => "0.0".to_string(),
        };
        s.push_str(&format!("let r{i}: f64 = {e};\n"));
    }
    for (k, r) in t.outputs.iter().enumerate() {
        s.push_str(&format!("out[{k}] = r{r};\n"));
    }
    s.push_str("}\n");
    println!("{s}");
    eprintln!("ops {} inputs {} outputs {}", t.arith_ops(), t.n_inputs, t.outputs.len());
}
