//! The one-screen summary `gsim check` prints for a valid model.

use crate::model::*;
use std::fmt::Write as _;

/// A short description of the model: its frames, bodies, coordinates, speeds,
/// inputs, variants and outputs.
pub fn summary(m: &Model) -> String {
    let mut s = String::new();
    let names = |v: Vec<&str>| if v.is_empty() { "(none)".to_string() } else { v.join(" ") };
    let _ = writeln!(s, "model {}", m.name);
    let _ = writeln!(s, "  frames       {:>3}: {}", m.frames.len(), names(m.frames.iter().map(|f| f.name.as_str()).collect()));
    let _ = writeln!(s, "  bodies       {:>3}: {}", m.bodies.len(), names(m.bodies.iter().map(|b| b.name.as_str()).collect()));
    let particles: Vec<&str> = m.points.iter().filter(|p| p.mass.is_some()).map(|p| p.name.as_str()).collect();
    if !particles.is_empty() {
        let _ = writeln!(s, "  particles    {:>3}: {}", particles.len(), names(particles));
    }
    let _ = writeln!(s, "  points       {:>3}: origin {}", m.points.len(), m.points[m.origin.index()].name);
    let _ = writeln!(s, "  coordinates  {:>3}: {}", m.coordinates.len(), names(m.coordinates.iter().map(|c| c.name.as_str()).collect()));
    let real: Vec<&str> = m.real_speeds().map(|(_, s)| s.name.as_str()).collect();
    let _ = writeln!(s, "  speeds       {:>3}: {}", real.len(), names(real));
    let aux: Vec<&str> = m.speeds.iter().filter(|s| s.auxiliary).map(|s| s.name.as_str()).collect();
    if !aux.is_empty() {
        let _ = writeln!(s, "  auxiliary    {:>3}: {}", aux.len(), names(aux));
        let _ = writeln!(s, "  reactions    {:>3}: {}", m.reactions.len(), names(m.reactions.iter().map(|r| r.name.as_str()).collect()));
    }
    let _ = writeln!(s, "  inputs       {:>3}: {}", m.inputs.len(), names(m.inputs.iter().map(|i| i.name.as_str()).collect()));
    let _ = writeln!(s, "  constants    {:>3}", m.constants.len());
    let _ = writeln!(s, "  loads        {:>3}{}", m.loads.len(), if m.gravity.is_some() { " + gravity" } else { "" });
    if !m.constraints.is_empty() {
        let _ = writeln!(s, "  constraints  {:>3}: {}", m.constraints.len(), names(m.constraints.iter().map(|c| c.name.as_str()).collect()));
    }
    if !m.limits.is_empty() {
        let _ = writeln!(s, "  limits       {:>3}: {}", m.limits.len(), names(m.limits.iter().map(|l| l.name.as_str()).collect()));
    }
    if !m.locks.is_empty() {
        let _ = writeln!(s, "  locks        {:>3}:", m.locks.len());
        for l in &m.locks {
            let _ = writeln!(s, "      {:<10} {} held by {}", l.name, m.speeds[l.speed.index()].name, m.inputs[l.held_by.index()].name);
        }
    }
    let _ = writeln!(s, "  variants     {:>3}:", m.variants.len());
    for (i, v) in m.variants.iter().enumerate() {
        let locks: Vec<&str> = v.locks.iter().map(|l| m.locks[l.index()].name.as_str()).collect();
        let mark = if i == m.initial_variant.index() { " (initial)" } else { "" };
        let _ = writeln!(s, "      {:<10} {}{}", v.name, if locks.is_empty() { "free".to_string() } else { locks.join(" ") }, mark);
    }
    if !m.actuators.is_empty() {
        let _ = writeln!(s, "  actuators    {:>3}: {}", m.actuators.len(), names(m.actuators.iter().map(|a| a.name.as_str()).collect()));
    }
    let _ = writeln!(s, "  outputs      {:>3}: {}", m.outputs.len(), names(m.outputs.iter().map(|o| o.name.as_str()).collect()));
    if !m.parameter_sets.is_empty() {
        let _ = writeln!(s, "  parameter sets {:>1}: {}", m.parameter_sets.len(), names(m.parameter_sets.iter().map(|p| p.name.as_str()).collect()));
    }
    s
}
