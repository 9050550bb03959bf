//! Physics of the derived equations: energy is conserved when nothing does
//! work (the thesis's internal-validity check, section 2.4.2), and workless
//! constraints stay satisfied.

use gsim_system::System;
use gsim_tests::*;
use sim_runtime::integrate::{DormandPrince54, DormandPrinceOptions, Integrator, StopReason};

/// Largest relative drift of KE + PE over `[0, t_end]`.
fn energy_drift(ode: &mut Ode<'_>, t_end: f64, tol: f64) -> (f64, usize) {
    let mut y = ode.initial();
    let e0 = ode.output(0.0, &y, "KE") + ode.output(0.0, &y, "PE");
    let mut samples: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut integ = DormandPrince54::new(y.len(), DormandPrinceOptions { rtol: tol, atol: tol, ..Default::default() });
    let mut observe = |t: f64, y: &[f64]| samples.push((t, y.to_vec()));
    let stop = integ.solve(ode, 0.0, &mut y, t_end, &mut [], &mut observe).expect("integrates");
    assert!(matches!(stop, StopReason::Reached));
    let steps = samples.len();
    let mut worst = 0.0f64;
    for (t, y) in samples.iter().step_by((steps / 2000).max(1)).chain(samples.last()) {
        let e = ode.output(*t, y, "KE") + ode.output(*t, y, "PE");
        worst = worst.max((e - e0).abs() / e0.abs().max(1e-300));
    }
    (worst, steps)
}

#[test]
fn golfer6_conserves_energy_without_damping_or_joint_torques() {
    let sys = &models::golfer6::Model;
    let free = sys.info().variant("EQNS1").unwrap();
    let mut ode = Ode::new(sys, free, &[("D", 0.0)]);
    let (drift, steps) = energy_drift(&mut ode, 0.5, 1e-13);
    eprintln!("golfer6: relative energy drift {drift:e} over 0.5 s ({steps} steps)");
    assert!(drift < 1e-9, "energy drift {drift:e}");
    // With the dampers on, energy is lost.
    let mut damped = Ode::new(sys, free, &[]);
    let (loss, _) = energy_drift(&mut damped, 0.2, 1e-9);
    assert!(loss > 1e-6, "damping should dissipate energy (drift {loss:e})");
}

#[test]
fn teaching_models_conserve_energy() {
    for (sys, t_end) in [
        (&models::pendulum::Model as &dyn System, 2.0),
        (&models::double_pendulum3d::Model, 1.0),
        (&models::top::Model, 1.0),
        (&models::spring_mass::Model, 2.0),
    ] {
        let mut ode = Ode::new(sys, 0, &[]);
        let (drift, steps) = energy_drift(&mut ode, t_end, 1e-12);
        eprintln!("{}: relative energy drift {drift:e} ({steps} steps)", sys.info().name);
        assert!(drift < 1e-9, "{}: energy drift {drift:e}", sys.info().name);
    }
}

/// The interpreter integrates the same trajectory as the compiled code.
#[test]
fn interpreted_model_conserves_energy_too() {
    let m = model("teaching/double-pendulum3d.gmodel");
    let interp = codegen::Interpreter::new(&m).unwrap();
    let mut ode = Ode::new(&interp, 0, &[]);
    let (drift, _) = energy_drift(&mut ode, 1.0, 1e-12);
    assert!(drift < 1e-9, "energy drift {drift:e}");
}

#[test]
fn fourbar_loop_stays_closed() {
    let sys = &models::fourbar::Model;
    let mut ode = Ode::new(sys, 0, &[]);
    let mut y = ode.initial();
    let mut integ = DormandPrince54::new(y.len(), DormandPrinceOptions { rtol: 1e-11, atol: 1e-11, ..Default::default() });
    let mut last = Vec::new();
    integ.solve(&mut ode, 0.0, &mut y, 1.0, &mut [], &mut |_t: f64, y: &[f64]| last = y.to_vec()).unwrap();
    let gap = ode.output(1.0, &last, "GAPX").abs().max(ode.output(1.0, &last, "GAPY").abs());
    let rate = ode.output(1.0, &last, "GAPRATE").abs();
    eprintln!("fourbar: loop gap {gap:e} m, gap rate {rate:e} m/s after 1 s");
    assert!(gap < 1e-7 && rate < 1e-7, "gap {gap:e}, rate {rate:e}");
}

/// Integrates `ode` from `y` over `[0, t_end]` tightly, returning the
/// accepted `(t, y)` samples.
fn trajectory(ode: &mut Ode<'_>, mut y: Vec<f64>, t_end: f64) -> Vec<(f64, Vec<f64>)> {
    let mut samples = vec![(0.0, y.clone())];
    let mut integ = DormandPrince54::new(y.len(), DormandPrinceOptions { rtol: 1e-12, atol: 1e-12, ..Default::default() });
    let stop = integ.solve(ode, 0.0, &mut y, t_end, &mut [], &mut |t: f64, y: &[f64]| samples.push((t, y.to_vec()))).expect("integrates");
    assert!(matches!(stop, StopReason::Reached));
    samples
}

/// The top's constants: mass, mass-centre height, axial and transverse
/// inertia about the mass centre, gravity.
fn top_constants(ode: &Ode<'_>) -> [f64; 5] {
    let info = ode.system.info();
    let c = |name: &str| info.constant_defaults[info.constant(name).unwrap()];
    [c("M"), c("H"), c("IAX"), c("ITR"), c("G")]
}

/// Energy cannot see a term that does no work, such as the gyroscopic
/// couple ω×Iω: angular momentum about the vertical through the fixed point
/// is conserved by the heavy top only if it is right.
#[test]
fn the_heavy_top_conserves_angular_momentum_about_the_vertical_and_its_axis() {
    let sys = &models::top::Model;
    let mut ode = Ode::new(sys, 0, &[]);
    let mut y = ode.initial();
    y[3] = 4.0; // a wobble across the spin, so that the top nutates
    let samples = trajectory(&mut ode, y, 1.0);
    let (h_vert0, h_axis0) = (ode.output(0.0, &samples[0].1, "HVERT"), ode.output(0.0, &samples[0].1, "HAXIS"));
    let nutation = samples.iter().map(|(_, y)| y[1]).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| (lo.min(q), hi.max(q)));
    assert!(nutation.1 - nutation.0 > 0.05, "the top nutates: {nutation:?} rad");
    let mut worst = (0.0f64, 0.0f64);
    for (t, y) in samples.iter().step_by(7) {
        worst.0 = worst.0.max((ode.output(*t, y, "HVERT") - h_vert0).abs() / h_vert0.abs());
        worst.1 = worst.1.max((ode.output(*t, y, "HAXIS") - h_axis0).abs() / h_axis0.abs());
    }
    eprintln!("top: angular momentum drift {:e} (vertical), {:e} (axis)", worst.0, worst.1);
    assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "drift {worst:?}");
}

/// Euler's equations without gravity: the angular velocity's component
/// across the symmetry axis turns in the body at λ = (I3 - I1)/I1·ω3, the
/// axial component stays (I1 the transverse inertia about the fixed point).
#[test]
fn the_torque_free_top_turns_its_angular_velocity_as_eulers_equations_say() {
    let sys = &models::top::Model;
    let mut ode = Ode::new(sys, 0, &[("G", 0.0)]);
    let [m, h, i3, itr, _] = top_constants(&ode);
    let i1 = itr + m * h * h;
    let mut y = ode.initial();
    let (a, w3) = (0.5, y[5]);
    y[3] = a;
    y[4] = 0.0;
    let lambda = (i3 - i1) / i1 * w3;
    let samples = trajectory(&mut ode, y, 0.5);
    assert!(lambda.abs() * 0.5 > 6.0, "several turns: λ = {lambda} rad/s");
    for (t, y) in &samples {
        let expected = [a * (lambda * t).cos(), a * (lambda * t).sin(), w3];
        for k in 0..3 {
            assert!((y[3 + k] - expected[k]).abs() < 1e-8 * w3, "t = {t}: W{} = {} vs {}", k + 1, y[3 + k], expected[k]);
        }
    }
}

/// The heavy top's steady precession: at nutation θ with axial spin ω3, the
/// top precesses steadily at the slow root Ω of
/// I1·cosθ·Ω² - I3·ω3·Ω + M·g·H = 0, and θ stays.
#[test]
fn the_heavy_top_precesses_steadily_at_the_rate_of_the_closed_form() {
    let sys = &models::top::Model;
    let mut ode = Ode::new(sys, 0, &[]);
    let [m, h, i3, itr, g] = top_constants(&ode);
    let i1 = itr + m * h * h;
    let mut y = ode.initial();
    let (theta, w3) = (y[1], y[5]);
    assert!(y[0] == 0.0 && y[2] == 0.0, "precession and spin start at 0");
    let (qa, qb, qc) = (i1 * theta.cos(), -i3 * w3, m * g * h);
    let omega = (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    // Body-fixed 3-1-3 angles with the spin angle 0: ω = (θ', Ω sinθ, Ω cosθ + ψ').
    y[3] = 0.0;
    y[4] = omega * theta.sin();
    assert!(ode.output(0.0, &y, "NUTATIONRATE").abs() < 1e-15, "no nutation rate at the start");
    let samples = trajectory(&mut ode, y, 1.0);
    let (t_end, y_end) = samples.last().unwrap();
    assert!(omega * t_end > 5.0, "more than a turn of precession: Ω = {omega} rad/s");
    for (t, y) in &samples {
        assert!((y[1] - theta).abs() < 1e-8, "t = {t}: nutation {} vs {theta} rad", y[1]);
        assert!((y[0] - omega * t).abs() < 1e-8 * omega, "t = {t}: precession {} vs {} rad", y[0], omega * t);
    }
    eprintln!("top: steady precession at {omega} rad/s, {:.3} rad after {t_end} s", y_end[0]);
}
