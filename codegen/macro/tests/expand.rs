//! The macro on real models: it compiles, and its equations are those of the
//! interpreter.

use gsim_system::{Scratch, System};

gmodel_macro::gmodel!("../../models/teaching/pendulum.gmodel");
gmodel_macro::gmodel!("../../models/tests/hostile-names.gmodel");

#[test]
fn macro_output_matches_the_interpreter() {
    for (file, sys) in [
        ("../../models/teaching/pendulum.gmodel", &pendulum::Model as &dyn System),
        ("../../models/tests/hostile-names.gmodel", &hostile_names::Model),
    ] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
        let m = model_dsl::compile_path(&path).unwrap().model;
        let interp = codegen::Interpreter::new(&m).unwrap();
        let info = sys.info();
        let mut x: Vec<f64> = (0..info.n_inputs()).map(|i| 0.3 + 0.01 * i as f64).collect();
        let c0 = info.constants_offset();
        x[c0..c0 + info.constants.len()].copy_from_slice(&info.constant_defaults);
        for v in 0..info.variants.len() {
            let (mut a, mut b) = (vec![0.0; info.full_len(v)], vec![0.0; info.full_len(v)]);
            sys.full(v, &x, &mut Scratch::for_system(sys), &mut a);
            interp.full(v, &x, &mut Scratch::for_system(&interp), &mut b);
            assert_eq!(a, b, "{file}");
        }
    }
}
