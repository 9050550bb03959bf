//! Where the operations of a variant's tape go.
use codegen::program::Program;
use codegen::tape::Tape;
fn main() {
    let path = std::env::args().nth(1).expect("usage: breakdown FILE");
    let c = model_dsl::compile_path(std::path::Path::new(&path)).unwrap();
    let eq = codegen::derive(&c.model).unwrap();
    let v = &eq.variants[0];
    let n = eq.layout.speeds.len();
    let nm = n * (n + 1) / 2;
    let groups: Vec<(&str, Vec<codegen::expr::ExprId>)> = vec![
        ("mass matrix", v.program.bindings[..nm].to_vec()),
        ("forcing", v.program.bindings[nm..nm + n].to_vec()),
        ("qdot", v.program.outputs[..eq.layout.coordinates.len()].to_vec()),
        ("all rhs", v.program.outputs[..v.rhs_len].to_vec()),
    ];
    let mut prev = 0;
    for (name, roots) in groups {
        let p = Program { bindings: v.program.bindings.clone(), outputs: roots.clone() };
        let t = Tape::build(&eq.arena, &p, roots.len(), &eq.layout, eq.layout.n_inputs()).unwrap();
        println!("{name:12} {} ops (cumulative-independent), tree {:.3e}", t.arith_ops(), t.tree_ops);
        let _ = prev;
        prev = t.arith_ops();
    }
    // M and f together:
    let roots: Vec<_> = v.program.bindings[..nm + n].to_vec();
    let p = Program { bindings: v.program.bindings.clone(), outputs: roots.clone() };
    let t = Tape::build(&eq.arena, &p, roots.len(), &eq.layout, eq.layout.n_inputs()).unwrap();
    println!("M+f {} ops", t.arith_ops());
    let mut counts = std::collections::BTreeMap::new();
    for op in &t.ops {
        let k = format!("{:?}", op).split('(').next().unwrap().to_string();
        let k = if let codegen::tape::Op::F1(f, _) = op { format!("F1 {:?}", f) } else { k };
        *counts.entry(k).or_insert(0) += 1;
    }
    println!("{counts:?}");
}
