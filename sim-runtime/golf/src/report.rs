//! Reports of a swing: the time series as CSV (one column per state, input,
//! reaction and output, units in the header) and plots as PNG and SVG — the
//! thesis's figures 3.1.1.1 (torques), 3.1.1.2 (coordinates), 3.1.2.3
//! (deflections), 3.1.2.4 (kick velocity), 3.2.3.3 (radial force) — and
//! stick-figure sequences in the swing plane and from behind.
//!
//! PNG text uses a font shipped with the crate (DejaVu Sans), so plots render
//! on a machine without fonts.

use sim_runtime::record::Row;
use crate::scenario::Scenario;
use gsim_system::ModelInfo;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system.
    #[error("cannot write {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A name the plots need is not in the model.
    #[error("{0}")]
    Missing(String),
}

fn io(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// A line plot: named series of `(x, y)`.
struct Plot<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<(String, Vec<(f64, f64)>)>,
    /// Equal scales on both axes (stick figures).
    equal: bool,
    /// Draw points joined per frame instead of time lines (stick figures).
    frames: Vec<Vec<(f64, f64)>>,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn bounds(p: &Plot<'_>) -> ((f64, f64), (f64, f64)) {
    let pts = p.series.iter().flat_map(|s| s.1.iter()).chain(p.frames.iter().flatten());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |a: f64, b: f64| {
        let d = if b > a { 0.05 * (b - a) } else { 1e-3 * a.abs().max(1.0) };
        (a - d, b + d)
    };
    let (mut xr, mut yr) = (pad(x0, x1), pad(y0, y1));
    if p.equal {
        let (w, h) = (xr.1 - xr.0, yr.1 - yr.0);
        if w > h * 1.5 {
            let c = 0.5 * (yr.0 + yr.1);
            yr = (c - w / 3.0, c + w / 3.0);
        } else {
            let c = 0.5 * (xr.0 + xr.1);
            xr = (c - h * 0.75, c + h * 0.75);
        }
    }
    (xr, yr)
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, p: &Plot<'_>) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let ((x0, x1), (y0, y1)) = bounds(p);
    let mut chart = ChartBuilder::on(&root)
        .caption(p.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart.configure_mesh().x_desc(p.x_label).y_desc(p.y_label).label_style(("sans-serif", 14)).draw().map_err(|e| e.to_string())?;
    for (i, (name, pts)) in p.series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied().filter(|q| q.0.is_finite() && q.1.is_finite()), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    let nf = p.frames.len().max(1);
    for (k, f) in p.frames.iter().enumerate() {
        let shade = (200.0 * (1.0 - k as f64 / nf as f64)) as u8;
        let c = RGBColor(shade, shade, 255 - shade / 2);
        chart.draw_series(LineSeries::new(f.iter().copied(), c.stroke_width(2))).map_err(|e| e.to_string())?;
        chart.draw_series(f.iter().map(|&q| Circle::new(q, 2, c.filled()))).map_err(|e| e.to_string())?;
    }
    if p.series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

fn write_plot(dir: &Path, stem: &str, p: &Plot<'_>) -> Result<(), ReportError> {
    // Each drawn into a temporary file, then renamed over the old one.
    let png = dir.join(format!("{stem}.png"));
    sim_runtime::files::replace_with(&png, |tmp| draw(BitMapBackend::new(tmp, (960, 600)).into_drawing_area(), p).map_err(std::io::Error::other))
        .map_err(|e| io(&png, e))?;
    let svg = dir.join(format!("{stem}.svg"));
    sim_runtime::files::replace_with(&svg, |tmp| draw(SVGBackend::new(tmp, (960, 600)).into_drawing_area(), p).map_err(std::io::Error::other))
        .map_err(|e| io(&svg, e))?;
    Ok(())
}

/// Writes a line plot of `series` (label, points) as `dir/stem.png` and
/// `dir/stem.svg`.
pub fn write_line_plot(dir: &Path, stem: &str, title: &str, x_label: &str, y_label: &str, series: Vec<(String, Vec<(f64, f64)>)>) -> Result<(), ReportError> {
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    write_plot(dir, stem, &Plot { title, x_label, y_label, series, equal: false, frames: vec![] })
}

/// Writes the plots of a recorded swing into `dir` (PNG and SVG each).
pub fn write_plots(dir: &Path, info: &ModelInfo, scenario: &Scenario, rows: &[Row]) -> Result<Vec<String>, ReportError> {
    // Registering twice is harmless; ignore "already registered".
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let out = |name: &str| info.output(name).ok_or_else(|| ReportError::Missing(format!("no output `{name}`")));
    let coord = |name: &str| info.coordinates.iter().position(|c| c == name);
    let series = |f: &dyn Fn(&Row) -> f64| -> Vec<(f64, f64)> { rows.iter().map(|r| (r.t, f(r))).collect() };
    let mut written = Vec::new();
    // Torque profiles (Fig. 3.1.1.1): the actuator inputs as applied.
    let torques = Plot {
        title: "Joint torques",
        x_label: "time (s)",
        y_label: "torque (N·m)",
        series: info.actuators.iter().map(|a| (format!("{} ({})", a.name, info.inputs[a.input]), series(&|r| r.inputs[a.input]))).collect(),
        equal: false,
        frames: vec![],
    };
    write_plot(dir, "torques", &torques)?;
    written.push("torques".to_string());
    // Coordinates (Fig. 3.1.1.2), degrees; the arm relative to the torso as the thesis plots it.
    let mut cs: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let golfer: Vec<&str> = info.coordinates.iter().map(String::as_str).filter(|c| !scenario.metrics.shaft_coordinates.iter().any(|s| s == c)).collect();
    for c in &golfer {
        let i = coord(c).expect("listed");
        cs.push((c.to_string(), series(&|r| r.y[i].to_degrees())));
    }
    if let (Some(a), Some(b)) = (coord("QA3"), coord("QB3")) {
        cs.push(("QB3 - QA3 (shoulder, relative)".into(), series(&|r| (r.y[b] - r.y[a]).to_degrees())));
    }
    write_plot(dir, "coordinates", &Plot { title: "Generalized coordinates", x_label: "time (s)", y_label: "angle (deg)", series: cs, equal: false, frames: vec![] })?;
    written.push("coordinates".to_string());
    let m = &scenario.metrics;
    let opt = |name: &Option<String>| name.as_deref().map(&out).transpose();
    let (lead, droop, kick) = (opt(&m.lead)?, opt(&m.droop)?, opt(&m.kick)?);
    // Shaft deflections (Fig. 3.1.2.3), those the scenario names.
    let mut deflections = Vec::new();
    if let Some(lead) = lead {
        deflections.push(("lead (+) / lag (-)".to_string(), series(&|r| 100.0 * r.outputs[lead])));
    }
    if let Some(droop) = droop {
        deflections.push(("toe-up (+) / toe-down (-)".to_string(), series(&|r| 100.0 * r.outputs[droop])));
    }
    if !deflections.is_empty() {
        write_plot(dir, "deflections", &Plot { title: "Shaft deflection", x_label: "time (s)", y_label: "deflection (cm)", series: deflections, equal: false, frames: vec![] })?;
        written.push("deflections".to_string());
    }
    if let Some(kick) = kick {
        write_plot(
            dir,
            "kick_velocity",
            &Plot { title: "Kick velocity", x_label: "time (s)", y_label: "kick velocity (m/s)", series: vec![("d(lead)/dt".into(), series(&|r| r.outputs[kick]))], equal: false, frames: vec![] },
        )?;
        written.push("kick_velocity".to_string());
    }
    if let Some(names) = &m.grip_force {
        let gf: Vec<usize> = names.iter().map(|n| out(n)).collect::<Result<_, _>>()?;
        write_plot(
            dir,
            "radial_force",
            &Plot {
                title: "Grip force on the club",
                x_label: "time (s)",
                y_label: "force (N)",
                series: vec![
                    ("radial (towards the hands)".into(), series(&|r| -r.outputs[gf[0]])),
                    ("tangential".into(), series(&|r| r.outputs[gf[1]].hypot(r.outputs[gf[2]]))),
                ],
                equal: false,
                frames: vec![],
            },
        )?;
        written.push("radial_force".to_string());
    }
    // Stick figures: ~16 frames, projected on the swing plane and from behind.
    let (Some(up), Some(hv), Some(plane_grip)) = (m.up, &m.head_velocity, m.plane_grip) else { return Ok(written) };
    if m.stick_points.is_empty() {
        return Ok(written);
    }
    let pts: Vec<[usize; 3]> = m.stick_points.iter().map(|p| Ok([out(&p[0])?, out(&p[1])?, out(&p[2])?])).collect::<Result<_, ReportError>>()?;
    if plane_grip >= pts.len() {
        return Err(ReportError::Missing(format!("the swing plane's grip point {plane_grip} is not among the {} stick points", pts.len())));
    }
    let along = [1.0, 0.0, 0.0];
    let across = [up[1] * along[2] - up[2] * along[1], up[2] * along[0] - up[0] * along[2], up[0] * along[1] - up[1] * along[0]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let step = (rows.len() / 16).max(1);
    let frames = |e1: [f64; 3], e2: [f64; 3]| -> Vec<Vec<(f64, f64)>> {
        rows.iter()
            .step_by(step)
            .chain(rows.last())
            .map(|r| {
                std::iter::once([0.0, 0.0, 0.0])
                    .chain(pts.iter().map(|p| [r.outputs[p[0]], r.outputs[p[1]], r.outputs[p[2]]]))
                    .map(|v| (dot(v, e1), dot(v, e2)))
                    .collect()
            })
            .collect()
    };
    // The swing-plane view looks along the clubhead's mean angular direction
    // about the grip, Σ (tip - grip) × v_head: the plane the club sweeps.
    let hv: Vec<usize> = hv.iter().map(|n| out(n)).collect::<Result<_, _>>()?;
    let head = pts.len() - 1;
    let mut nsum = [0.0f64; 3];
    for r in rows {
        let g = [r.outputs[pts[plane_grip][0]], r.outputs[pts[plane_grip][1]], r.outputs[pts[plane_grip][2]]];
        let h = [r.outputs[pts[head][0]], r.outputs[pts[head][1]], r.outputs[pts[head][2]]];
        let d = [h[0] - g[0], h[1] - g[1], h[2] - g[2]];
        let v = [r.outputs[hv[0]], r.outputs[hv[1]], r.outputs[hv[2]]];
        let c = [d[1] * v[2] - d[2] * v[1], d[2] * v[0] - d[0] * v[2], d[0] * v[1] - d[1] * v[0]];
        for k in 0..3 {
            nsum[k] += c[k];
        }
    }
    let nn = dot(nsum, nsum).sqrt().max(1e-12);
    let normal = [nsum[0] / nn, nsum[1] / nn, nsum[2] / nn];
    let a_in = [along[0] - dot(along, normal) * normal[0], along[1] - dot(along, normal) * normal[1], along[2] - dot(along, normal) * normal[2]];
    let an = dot(a_in, a_in).sqrt().max(1e-12);
    let e1 = [a_in[0] / an, a_in[1] / an, a_in[2] / an];
    let mut in_plane = [normal[1] * e1[2] - normal[2] * e1[1], normal[2] * e1[0] - normal[0] * e1[2], normal[0] * e1[1] - normal[1] * e1[0]];
    if dot(in_plane, up) < 0.0 {
        in_plane = [-in_plane[0], -in_plane[1], -in_plane[2]];
    }
    let along = e1;
    write_plot(
        dir,
        "stick_swing_plane",
        &Plot { title: "Swing, in the plane the club sweeps", x_label: "target line, in the plane (m)", y_label: "in the plane, up (m)", series: vec![], equal: true, frames: frames(along, in_plane) },
    )?;
    written.push("stick_swing_plane".to_string());
    write_plot(
        dir,
        "stick_behind",
        &Plot { title: "Swing, from behind (looking down the target line)", x_label: "across the target line (m)", y_label: "up (m)", series: vec![], equal: true, frames: frames(across, up) },
    )?;
    written.push("stick_behind".to_string());
    Ok(written)
}
