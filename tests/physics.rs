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
