//! Each construct of the language, lowered and evaluated by the interpreter,
//! against its closed form at a chosen state: the scalar operators and
//! functions, vectors and dyadics, velocities and accelerations in a moving
//! frame, the mass-property queries, `kindiffs`, limits, each constraint's
//! reactions, and what may not be used where.
//!
//! The oracle (`equations.rs`) checks the equations of whole models; these
//! check the pieces a model may use that the bundled models use rarely or
//! only where an error would cancel.

use codegen::Interpreter;
use gsim_system::System;
use std::path::Path;

/// A model from text, derived for the interpreter.
fn interpreter(text: &str) -> Interpreter {
    let compiled = model_dsl::compile_str(Path::new("lowering.gmodel"), text).unwrap_or_else(|e| panic!("{}", e.render()));
    Interpreter::new(&compiled.model).unwrap_or_else(|e| panic!("derive: {e}"))
}

/// The full evaluation of variant 0 at `t`, the named coordinates, speeds
/// and inputs (others zero), the constants at their defaults.
struct Evaluation<'a> {
    system: &'a Interpreter,
    out: Vec<f64>,
}

impl Evaluation<'_> {
    fn at<'a>(system: &'a Interpreter, t: f64, values: &[(&str, f64)]) -> Evaluation<'a> {
        let info = system.info();
        let mut x = vec![0.0; info.n_inputs()];
        x[0] = t;
        let nq = info.coordinates.len();
        x[info.constants_offset()..info.inputs_offset()].copy_from_slice(&info.constant_defaults);
        for &(name, v) in values {
            let slot = if let Some(i) = info.coordinates.iter().position(|c| c == name) {
                1 + i
            } else if let Some(i) = info.speeds.iter().position(|c| c == name) {
                1 + nq + i
            } else if let Some(i) = info.input(name) {
                info.inputs_offset() + i
            } else {
                panic!("no coordinate, speed or input `{name}`")
            };
            x[slot] = v;
        }
        let mut out = vec![0.0; info.full_len(0)];
        let mut scratch = vec![0.0; system.scratch_len()];
        system.eval_full(0, &x, &mut scratch, &mut out);
        Evaluation { system, out }
    }

    fn output(&self, name: &str) -> f64 {
        let info = self.system.info();
        let i = info.output(name).unwrap_or_else(|| panic!("no output `{name}`"));
        self.out[info.rhs_len(0) + info.reactions.len() + i]
    }

    fn udot(&self, name: &str) -> f64 {
        let info = self.system.info();
        let i = info.speeds.iter().position(|s| s == name).unwrap_or_else(|| panic!("no speed `{name}`"));
        self.out[info.coordinates.len() + i]
    }

    fn qdot(&self, name: &str) -> f64 {
        let info = self.system.info();
        let i = info.coordinates.iter().position(|s| s == name).unwrap_or_else(|| panic!("no coordinate `{name}`"));
        self.out[i]
    }
}

fn assert_near(what: &str, got: f64, want: f64) {
    assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "{what}: {got} vs {want}");
}

// A body B turning about N3 = B3 with its mass centre on the axis, driven by
// T, and a particle PT sliding along N1 at height H, pushed by F, with a stop.
const SCENE: &str = r#"
newtonian N
bodies B
particles PT
points O, BP
constants MB = 2 kg, I1 : kg*m^2 = 0.1, I2 : kg*m^2 = 0.2, I3 : kg*m^2 = 0.3
constants MP = 0.5 kg, H = 0.4 m, R = 0.7 m
constants C1 = 1.7, C2 = 0.6
constants XL = -0.2 m, XU = 0.25 m, KS = 300 N/m, CS = 4 N*s/m
coordinates Q, X : m
speeds U, V : m/s
specified T : N*m, F : N
mass B = MB, PT = MP
inertia B, I1, I2, I3
simprot(N, B, 3, Q)
Q' = U
X' = V
P_O_BO> = 0>
P_O_BP> = R*B1>
P_O_PT> = X*N1> + H*N2>
torque(B, T*N3>)
force(PT, F*N1>)
limit STOP(coordinate = X, lower = XL, upper = XU, stiffness = KS, damping = CS)

output ADD = C1 + C2, SUB = C1 - C2, MUL = C1*C2, DIV = C1/C2, POW = C1^C2, NEG = -C1
output FSIN = sin(Q), FCOS = cos(Q), FTAN = tan(Q), FASIN = asin(C2), FACOS = acos(C2)
output FATAN = atan(C1), FSQRT = sqrt(C1), FEXP = exp(C2), FLOG = log(C1), FABS = abs(C2 - C1)
output FSIGN = sign(C2 - C1), FATAN2 = atan2(C2, -C1)
output VNEG = dot(-B1>, N1>), VSUB = dot(N1> - B1>, N1>), VCROSS = dot(cross(N1>, B1>), N3>)
output VUNIT = dot(unitvec(P_O_PT>), N1>)
output PREV1 = dot(P_PT_BP>, N1>), PREV2 = dot(P_PT_BP>, N2>)
output VBP1 = dot(V_BP_N>, N1>), VBP2 = dot(V_BP_N>, N2>)
output VPTB1 = dot(V_PT_B>, N1>), VPTB2 = dot(V_PT_B>, N2>)
output APTB1 = dot(A_PT_B>, N1>), APTB2 = dot(A_PT_B>, N2>)
output APTN1 = dot(A_PT_N>, N1>)
output WNB = dot(W_N_B>, N3>), ALF = dot(ALF_B_N>, N3>)
output DTN = dot(dt(P_O_BP>, N), N2>), DTB = dot(dt(X*N1>, B), N2>)
output TOTALMASS = mass(B, PT)
output CM1 = dot(cm(O, B, PT), N1>), CM2 = dot(cm(O, B, PT), N2>)
output IN11 = dot(N1>, inertia(O, B, PT), N1>), IN12 = dot(N1>, inertia(O, B, PT), N2>)
output IN22 = dot(N2>, inertia(O, B, PT), N2>), IN33 = dot(N3>, inertia(O, B, PT), N3>)
output PRIN1 = principal(inertia(O, B, PT), 1), PRIN3 = principal(inertia(O, B, PT), 3)
output DYDOT = dot(dot(outer(N1>, N2>), N2>), N1>), DOTDY = dot(dot(N2>, outer(N1>, N2>)), N1>)
output DOTDY2 = dot(dot(N1>, outer(N1>, N2>)), N2>)
output KE = ke(), PE = pe(), POWER = power()
"#;

#[test]
fn scalar_operators_and_functions_take_their_values() {
    let s = interpreter(SCENE);
    let q = 0.83;
    let e = Evaluation::at(&s, 0.0, &[("Q", q)]);
    let (c1, c2) = (1.7f64, 0.6f64);
    for (name, want) in [
        ("ADD", c1 + c2),
        ("SUB", c1 - c2),
        ("MUL", c1 * c2),
        ("DIV", c1 / c2),
        ("POW", c1.powf(c2)),
        ("NEG", -c1),
        ("FSIN", q.sin()),
        ("FCOS", q.cos()),
        ("FTAN", q.tan()),
        ("FASIN", c2.asin()),
        ("FACOS", c2.acos()),
        ("FATAN", c1.atan()),
        ("FSQRT", c1.sqrt()),
        ("FEXP", c2.exp()),
        ("FLOG", c1.ln()),
        ("FABS", (c2 - c1).abs()),
        ("FSIGN", -1.0),
        ("FATAN2", c2.atan2(-c1)),
    ] {
        assert_near(name, e.output(name), want);
    }
}

#[test]
fn vectors_and_dyadics_take_their_values() {
    let s = interpreter(SCENE);
    let (q, u, x, v) = (0.83f64, 1.9, 0.1, -0.7);
    let (h, r, mb, mp) = (0.4, 0.7, 2.0, 0.5);
    let (i1, i2, i3) = (0.1, 0.2, 0.3);
    let e = Evaluation::at(&s, 0.0, &[("Q", q), ("U", u), ("X", x), ("V", v)]);
    let (c, sn) = (q.cos(), q.sin());
    assert_near("-B1", e.output("VNEG"), -c);
    assert_near("N1 - B1", e.output("VSUB"), 1.0 - c);
    assert_near("N1 x B1", e.output("VCROSS"), sn);
    assert_near("unit", e.output("VUNIT"), x / (x * x + h * h).sqrt());
    // From PT to BP, across the point tree.
    assert_near("P_PT_BP 1", e.output("PREV1"), r * c - x);
    assert_near("P_PT_BP 2", e.output("PREV2"), r * sn - h);
    assert_near("V_BP_N 1", e.output("VBP1"), -r * u * sn);
    assert_near("V_BP_N 2", e.output("VBP2"), r * u * c);
    // In B: v_N - w x r, with w = U N3 and r = (X, H).
    assert_near("V_PT_B 1", e.output("VPTB1"), v + u * h);
    assert_near("V_PT_B 2", e.output("VPTB2"), -u * x);
    assert_near("W_N_B", e.output("WNB"), -u);
    assert_near("dt(P_O_BP, N)", e.output("DTN"), r * u * c);
    assert_near("dt(X N1, B)", e.output("DTB"), -u * x);
    assert_near("mass", e.output("TOTALMASS"), mb + mp);
    assert_near("cm 1", e.output("CM1"), mp * x / (mb + mp));
    assert_near("cm 2", e.output("CM2"), mp * h / (mb + mp));
    // B's central inertia turned by Q, and the particle's parallel axes.
    let inertia = [
        [i1 * c * c + i2 * sn * sn + mp * h * h, (i1 - i2) * sn * c - mp * x * h, 0.0],
        [(i1 - i2) * sn * c - mp * x * h, i1 * sn * sn + i2 * c * c + mp * x * x, 0.0],
        [0.0, 0.0, i3 + mp * (x * x + h * h)],
    ];
    assert_near("I11", e.output("IN11"), inertia[0][0]);
    assert_near("I12", e.output("IN12"), inertia[0][1]);
    assert_near("I22", e.output("IN22"), inertia[1][1]);
    assert_near("I33", e.output("IN33"), inertia[2][2]);
    let m = nalgebra::Matrix3::from_fn(|i, j| inertia[i][j]);
    let mut eig: Vec<f64> = m.symmetric_eigen().eigenvalues.iter().copied().collect();
    eig.sort_by(f64::total_cmp);
    assert_near("principal 1", e.output("PRIN1"), eig[0]);
    assert_near("principal 3", e.output("PRIN3"), eig[2]);
    // (a b).v = a (b.v), v.(a b) = (v.a) b.
    assert_near("(N1 N2).N2", e.output("DYDOT"), 1.0);
    assert_near("N2.(N1 N2)", e.output("DOTDY"), 0.0);
    assert_near("N1.(N1 N2)", e.output("DOTDY2"), 1.0);
}

#[test]
fn accelerations_in_a_moving_frame_and_the_loads_take_their_values() {
    let s = interpreter(SCENE);
    let (q, u, x, v, t, f) = (0.83f64, 1.9, 0.1, -0.7, 0.45, 2.5);
    let (h, mp, i3) = (0.4, 0.5, 0.3);
    // Inside the stop: only T and F act.
    let e = Evaluation::at(&s, 0.0, &[("Q", q), ("U", u), ("X", x), ("V", v), ("T", t), ("F", f)]);
    let (ud, vd) = (t / i3, f / mp);
    assert_near("U'", e.udot("U"), ud);
    assert_near("V'", e.udot("V"), vd);
    assert_near("ALF_B_N", e.output("ALF"), ud);
    assert_near("A_PT_N", e.output("APTN1"), vd);
    // a_B = a_N - 2 w x v_B - w x (w x r) - alpha x r, all about N3.
    let vb = [v + u * h, -u * x];
    let a_b1 = vd + 2.0 * u * vb[1] + u * u * x + ud * h;
    let a_b2 = -2.0 * u * vb[0] + u * u * h - ud * x;
    assert_near("A_PT_B 1", e.output("APTB1"), a_b1);
    assert_near("A_PT_B 2", e.output("APTB2"), a_b2);
    assert_near("KE", e.output("KE"), 0.5 * i3 * u * u + 0.5 * mp * v * v);
    assert_near("PE inside the stop", e.output("PE"), 0.0);
    assert_near("power", e.output("POWER"), t * u + f * v);
}

#[test]
fn a_limit_pushes_back_beyond_each_bound_and_nowhere_else() {
    let s = interpreter(SCENE);
    let (mp, ks, cs, xl, xu, f) = (0.5, 300.0, 4.0, -0.2, 0.25, 2.5);
    for (x, v, force) in [
        (0.3, 0.8, -ks * (0.3 - xu) - cs * 0.8),
        (-0.35, -0.6, ks * (xl + 0.35) - cs * -0.6),
        (0.2, 0.8, 0.0),
        (-0.15, -0.6, 0.0),
    ] {
        let e = Evaluation::at(&s, 0.0, &[("X", x), ("V", v), ("F", f)]);
        assert_near(&format!("V' at X = {x}"), e.udot("V"), (f + force) / mp);
        let gap = if x > xu { x - xu } else if x < xl { xl - x } else { 0.0 };
        assert_near(&format!("PE at X = {x}"), e.output("PE"), 0.5 * ks * gap * gap);
        let damping = if gap > 0.0 { cs * v * v } else { 0.0 };
        assert_near(&format!("power at X = {x}"), e.output("POWER"), f * v - damping);
    }
}

#[test]
fn kindiffs_inverts_the_given_angular_velocity_of_each_kind_of_rotation() {
    let one_axis = |axis: &str, angle: &str| {
        format!(
            "newtonian N\nbodies A\npoints O\ncoordinates Q\nspeeds U\nmass A = 1 kg\n\
             inertia A, 1 kg*m^2, 1 kg*m^2, 1 kg*m^2\nsimprot(N, A, {axis}, {angle})\n\
             W_A_N> = 2*U*N3>\nkindiffs(N, A)\nP_O_AO> = 0>\n"
        )
    };
    for (axis, angle, rate) in [("3", "Q", 2.0), ("-3", "Q", -2.0)] {
        let s = interpreter(&one_axis(axis, angle));
        let e = Evaluation::at(&s, 0.0, &[("Q", 0.4), ("U", 1.5)]);
        assert_near(&format!("Q' about {axis} by {angle}"), e.qdot("Q"), rate * 1.5);
    }
    // Body-fixed 3-1-3 angles from the body-fixed components of omega.
    let s = interpreter(
        "newtonian N\nbodies A\npoints O\ncoordinates Q1, Q2, Q3\nspeeds W1, W2, W3\nmass A = 1 kg\n\
         inertia A, 1 kg*m^2, 2 kg*m^2, 3 kg*m^2\ndircos(N, A, body313, Q1, Q2, Q3)\n\
         W_A_N> = W1*A1> + W2*A2> + W3*A3>\nkindiffs(N, A)\nP_O_AO> = 0>\n",
    );
    let (q2, q3, w1, w2, w3) = (0.7f64, -1.1f64, 0.4, -1.3, 2.2);
    let e = Evaluation::at(&s, 0.0, &[("Q1", 0.3), ("Q2", q2), ("Q3", q3), ("W1", w1), ("W2", w2), ("W3", w3)]);
    let q1d = (w1 * q3.sin() + w2 * q3.cos()) / q2.sin();
    assert_near("Q1'", e.qdot("Q1"), q1d);
    assert_near("Q2'", e.qdot("Q2"), w1 * q3.cos() - w2 * q3.sin());
    assert_near("Q3'", e.qdot("Q3"), w3 - q1d * q2.cos());
}

#[test]
fn each_constraint_reports_the_reaction_of_its_own_rows() {
    // Two particles held by two constraints (the second a vector): each
    // reaction balances the applied force and gravity.
    let s = interpreter(
        "newtonian N\nparticles P1, P2\npoints O\nconstants M1 = 1.5 kg, M2 = 0.5 kg, G = 9.81 m/s^2\n\
         coordinates X1 : m, Y1 : m, Z1 : m, X2 : m, Y2 : m, Z2 : m\n\
         speeds U1 : m/s, U2 : m/s, U3 : m/s, U4 : m/s, U5 : m/s, U6 : m/s\n\
         specified FX : N, FY : N, FZ : N\nmass P1 = M1, P2 = M2\n\
         X1' = U1\nY1' = U2\nZ1' = U3\nX2' = U4\nY2' = U5\nZ2' = U6\n\
         P_O_P1> = X1*N1> + Y1*N2> + Z1*N3>\nP_O_P2> = X2*N1> + Y2*N2> + Z2*N3>\n\
         gravity(-G*N3>)\nforce(P2, FX*N1> + FY*N2> + FZ*N3>)\n\
         constrain FLOOR: dot(P_O_P1>, N3>) = 0\nconstrain HOLD: P_O_P2> = 0>\n",
    );
    let (fx, fy, fz) = (3.0, -5.0, 7.0);
    let e = Evaluation::at(&s, 0.0, &[("FX", fx), ("FY", fy), ("FZ", fz)]);
    assert_near("FLOOR_F", e.output("FLOOR_F"), 1.5 * 9.81);
    assert_near("HOLD_F1", e.output("HOLD_F1"), -fx);
    assert_near("HOLD_F2", e.output("HOLD_F2"), -fy);
    assert_near("HOLD_F3", e.output("HOLD_F3"), -fz + 0.5 * 9.81);
    for speed in ["U3", "U4", "U5", "U6"] {
        assert_near(&format!("{speed}'"), e.udot(speed), 0.0);
    }
}

#[test]
fn what_defines_the_kinematics_may_not_use_them() {
    let with = |kindiff: &str| {
        format!(
            "newtonian N\nbodies A\npoints O, TIP\nconstants L = 1 m\ncoordinates Q\nspeeds U\nmass A = 1 kg\n\
             inertia A, 1 kg*m^2, 1 kg*m^2, 1 kg*m^2\nsimprot(N, A, 3, Q)\nP_O_AO> = 0>\n\
             P_O_TIP> = L*A1>\nQ' = {kindiff}\n"
        )
    };
    for (kindiff, what) in [
        ("U + dot(V_TIP_N>, N2>)/(1 m)", "a velocity"),
        ("U + dot(W_A_N>, N3>)", "an angular velocity"),
        ("U + ke()/(1 kg*m^2/s)", "kinetic energy"),
    ] {
        let compiled = model_dsl::compile_str(Path::new("guard.gmodel"), &with(kindiff)).unwrap_or_else(|e| panic!("{}", e.render()));
        let err = match Interpreter::new(&compiled.model) {
            Ok(_) => panic!("`Q' = {kindiff}` derived"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(&format!("{what} cannot be used in an orientation, a kinematic equation")), "{kindiff}: {err}");
    }
}
