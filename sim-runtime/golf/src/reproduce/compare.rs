//! The readings side by side, and the thesis's §4.7 conclusions judged for
//! each: the part of `REPORT.md` that compares what the readings of the
//! thesis give.
//!
//! Each conclusion is judged by a criterion written down here before any
//! number is seen, from the conclusion's own words; the same criterion is
//! applied to the thesis's printed numbers where they suffice, as a check
//! that it says what the thesis says.

use super::{
    CLUBS, COM_LEAD, COM_TOE, GOLFERS, MEDIUM, REGULAR, RIGID, ReadingResults, TABLE_3_1_2_1, TABLE_3_2_1_1, THESIS_GRIP_LOADS,
    THESIS_SWEEP_MEDIUM, cell, spread,
};
use std::fmt::Write as _;

/// Peak deflections within this fraction of the thesis's: the model
/// reproduces the shaft's behaviour (conclusion 1).
const PEAK_TOLERANCE: f64 = 0.30;
/// Clubhead speeds across the flexible clubs within this (m/s): the shaft
/// does not change the speed (conclusion 4; the bound the issue of the
/// reproduction decision set).
const NO_INFLUENCE: f64 = 0.2;
/// The reversed centre of mass moves the deflection by this range of
/// multiples of the in-line one: proportional to the offset (conclusion 7).
const PROPORTIONAL: (f64, f64) = (1.5, 2.5);

/// The values of every reading, joined: `a / b`.
fn joined(values: impl IntoIterator<Item = f64>, digits: usize) -> String {
    values.into_iter().map(|v| cell(v, digits)).collect::<Vec<_>>().join(" / ")
}

/// Table 3.1.2.1 and 3.2.1.1, the sweep, the centre of mass, the replay and
/// the timing of the releases, every cell the readings' values in order with
/// the thesis's in brackets.
pub(super) fn side_by_side(report: &mut String, readings: &[ReadingResults]) {
    let order = readings.iter().map(|r| format!("`{}`", r.name)).collect::<Vec<_>>().join(" / ");
    writeln!(report, "## The readings side by side\n").unwrap();
    writeln!(report, "Every cell: {order} (thesis).\n").unwrap();

    writeln!(report, "### Table 3.1.2.1\n").unwrap();
    let combos: Vec<(&str, &str)> = GOLFERS.iter().flat_map(|g| CLUBS.iter().map(move |c| (*g, *c))).collect();
    writeln!(report, "| quantity | {} |", combos.iter().map(|(g, c)| format!("{g}/{c}")).collect::<Vec<_>>().join(" | ")).unwrap();
    writeln!(report, "| --- |{}", " --- |".repeat(combos.len())).unwrap();
    for (key, label, thesis) in TABLE_3_1_2_1 {
        let cells: Vec<String> = combos
            .iter()
            .zip(thesis)
            .map(|((g, c), t)| format!("{} ({t:.2})", joined(readings.iter().map(|r| r.swings.get(g, c).metric(key)), 2)))
            .collect();
        writeln!(report, "| {label} | {} |", cells.join(" | ")).unwrap();
    }
    let cells: Vec<String> = combos.iter().map(|(g, c)| joined(readings.iter().map(|r| r.swings.get(g, c).metric("impact_time")), 3)).collect();
    writeln!(report, "| Impact time (s) | {} |", cells.join(" | ")).unwrap();
    writeln!(report).unwrap();
    writeln!(report, "| spread of clubhead speed across the flexible clubs (m/s) | {} |", GOLFERS.join(" | ")).unwrap();
    writeln!(report, "| --- |{}", " --- |".repeat(GOLFERS.len())).unwrap();
    let spreads: Vec<String> = (0..GOLFERS.len())
        .map(|i| format!("{} ({:.2})", joined(readings.iter().map(|r| speed_spread(r, GOLFERS[i])), 3), spread(&TABLE_3_1_2_1[0].2[3 * i..3 * i + 3])))
        .collect();
    writeln!(report, "| | {} |\n", spreads.join(" | ")).unwrap();

    if readings.iter().all(|r| r.swings.0.iter().any(|p| p.setup.club == RIGID)) {
        writeln!(report, "### Table 3.2.1.1\n").unwrap();
        writeln!(report, "| golfer | rigid club (m/s) | fastest flexible club | its speed (m/s) | difference (m/s) |").unwrap();
        writeln!(report, "| --- | --- | --- | --- | --- |").unwrap();
        for (g, (t_rigid, t_club, t_best)) in GOLFERS.iter().zip(TABLE_3_2_1_1) {
            let rigid: Vec<f64> = readings.iter().map(|r| r.swings.get(g, RIGID).metric("clubhead_speed")).collect();
            let best: Vec<(&str, f64)> = readings
                .iter()
                .map(|r| {
                    let p = r.swings.fastest_flexible(g);
                    (p.setup.club.as_str(), p.metric("clubhead_speed"))
                })
                .collect();
            writeln!(
                report,
                "| {g} | {} ({t_rigid:.2}) | {} ({t_club}) | {} ({t_best:.2}) | {} ({:.2}) |",
                joined(rigid.iter().copied(), 2),
                best.iter().map(|b| b.0).collect::<Vec<_>>().join(" / "),
                joined(best.iter().map(|b| b.1), 2),
                joined(best.iter().zip(&rigid).map(|(b, r)| b.1 - r), 2),
                t_best - t_rigid
            )
            .unwrap();
        }
        writeln!(report).unwrap();
    }

    if readings.iter().all(|r| r.sweep.is_some()) {
        writeln!(report, "### §3.1.3: one swing, shaft stiffness from 50 to 150 %\n").unwrap();
        writeln!(report, "| golfer | speed at 50 % (m/s) | at 100 % | at 150 % | stiffness of the best objective (%) |").unwrap();
        writeln!(report, "| --- | --- | --- | --- | --- |").unwrap();
        for (i, g) in GOLFERS.iter().enumerate() {
            let row = |k: usize| joined(readings.iter().map(|r| r.sweep.as_ref().expect("checked")[i].speed[k]), 2);
            let thesis = |v: f64| if *g == MEDIUM { format!(" ({v:.2})") } else { String::new() };
            writeln!(
                report,
                "| {g} | {}{} | {}{} | {} | {} (100) |",
                row(0),
                thesis(THESIS_SWEEP_MEDIUM.0),
                row(1),
                thesis(THESIS_SWEEP_MEDIUM.1),
                row(2),
                joined(readings.iter().map(|r| r.sweep.as_ref().expect("checked")[i].best_percent), 0)
            )
            .unwrap();
        }
        writeln!(report).unwrap();
    }

    if readings.iter().all(|r| r.com.is_some()) {
        writeln!(report, "### §3.2.2: the clubhead's centre of mass moved (Golfer-{MEDIUM}, Club-{REGULAR}), deflection at impact (cm)\n").unwrap();
        writeln!(report, "| offset moved | normal | in-line | reversed |").unwrap();
        writeln!(report, "| --- | --- | --- | --- |").unwrap();
        for (constant, thesis, pick) in [(COM_TOE.0, COM_TOE.1, 0), (COM_LEAD.0, COM_LEAD.1, 1)] {
            let cells: Vec<String> = (0..3)
                .map(|k| {
                    let ours = readings.iter().map(|r| {
                        let c = r.com.as_ref().expect("checked");
                        if pick == 0 { c.toe[k] } else { c.lead[k] }
                    });
                    format!("{} ({:.2})", joined(ours, 2), thesis[k])
                })
                .collect();
            let what = if pick == 0 { "toe-up (+) / toe-down (-)" } else { "lead (+) / lag (-)" };
            writeln!(report, "| `{constant}`, {what} | {} |", cells.join(" | ")).unwrap();
        }
        writeln!(report).unwrap();
    }

    if readings.iter().all(|r| r.radial.is_some()) {
        writeln!(report, "### §3.2.3: the club alone under the grip loads of Golfer-{MEDIUM}'s Club-{REGULAR} swing, at impact (cm)\n").unwrap();
        writeln!(report, "| grip loads | lead | toe-up (+) / toe-down (-) |").unwrap();
        writeln!(report, "| --- | --- | --- |").unwrap();
        for (k, label) in ["all", "radial force removed", "radial force alone"].into_iter().enumerate() {
            let radial = |r: &ReadingResults| r.radial.as_ref().expect("checked").impact[k];
            writeln!(
                report,
                "| {label} | {} ({:.2}) | {} ({:.2}) |",
                joined(readings.iter().map(|r| radial(r).0), 2),
                THESIS_GRIP_LOADS[k].0,
                joined(readings.iter().map(|r| radial(r).1), 2),
                THESIS_GRIP_LOADS[k].1
            )
            .unwrap();
        }
        writeln!(report).unwrap();
    }

    writeln!(report, "### §3.1.1: the timing of Golfer-{MEDIUM}'s Club-{REGULAR} swing\n").unwrap();
    writeln!(report, "The thesis (Fig. 3.1.1.2): the shoulder moves at about 0.10 s, the wrist 0.12 s, the arm rotation 0.20 s.\n").unwrap();
    writeln!(report, "| reading | controls (s) | variants (the joints let go) | impact (s) |").unwrap();
    writeln!(report, "| --- | --- | --- | --- |").unwrap();
    for r in readings {
        let p = r.swings.get(MEDIUM, REGULAR);
        let names = sim_runtime::controls::control_names(p.setup.info());
        let controls: Vec<String> = names.iter().zip(&p.controls).map(|(n, v)| format!("{n} {v:.3}")).collect();
        let (phases, impact) = match &p.sim {
            Ok(s) => (s.metrics.phases.iter().map(|(v, t)| format!("{v} at {t:.3}")).collect::<Vec<_>>().join(", "), cell(s.metrics.impact_time, 3)),
            Err(e) => (format!("no swing: {e}"), "—".to_string()),
        };
        writeln!(report, "| `{}` | {} | {phases} | {impact} |", r.name, controls.join(", ")).unwrap();
    }
    writeln!(report).unwrap();
}

/// Largest minus smallest clubhead speed of a golfer's flexible clubs.
fn speed_spread(r: &ReadingResults, golfer: &str) -> f64 {
    spread(&CLUBS.map(|c| r.swings.get(golfer, c).metric("clubhead_speed")))
}


/// A conclusion judged: whether it holds (`None`: not decidable from what
/// was measured), and the numbers that decide it.
struct Verdict {
    holds: Option<bool>,
    evidence: String,
}

impl Verdict {
    fn cell(&self) -> String {
        let word = match self.holds {
            Some(true) => "**reproduced**",
            Some(false) => "**not reproduced**",
            None => "not decided",
        };
        format!("{word}: {}", self.evidence)
    }
}

/// The deflections the conclusions read, for one set of swings: ours (a
/// reading's) or the thesis's printed ones.
struct Deflections {
    /// `(golfer, club)` → (lead, toe) at impact (cm), Table 3.1.2.1's nine.
    impact: Vec<((&'static str, &'static str), (f64, f64))>,
    /// Clubhead speeds of the same nine.
    speed: Vec<f64>,
    /// Largest toe-up and largest lag of the nine (cm).
    peaks: Vec<(f64, f64)>,
    /// §3.2.3 at impact: all loads, radial removed, radial alone (lead, toe).
    radial: Option<[(f64, f64); 3]>,
    /// §3.2.3 at 90 % of the downswing, the same three.
    radial_late: Option<[(f64, f64); 3]>,
    /// §3.2.2: toe and lead, normal / in-line / reversed.
    com: Option<([f64; 3], [f64; 3])>,
}

impl Deflections {
    fn nine() -> Vec<(&'static str, &'static str)> {
        GOLFERS.iter().flat_map(|g| CLUBS.iter().map(move |c| (*g, *c))).collect()
    }

    fn of(r: &ReadingResults) -> Deflections {
        let nine = Self::nine();
        let get = |(g, c): (&str, &str), key: &str| r.swings.get(g, c).metric(key);
        Deflections {
            impact: nine.iter().map(|&gc| (gc, (get(gc, "lead_cm"), get(gc, "toe_down_cm")))).collect(),
            speed: nine.iter().map(|&gc| get(gc, "clubhead_speed")).collect(),
            peaks: nine.iter().map(|&gc| (get(gc, "max_toe_up_cm"), get(gc, "max_lag_cm"))).collect(),
            radial: r.radial.as_ref().map(|x| x.impact),
            radial_late: r.radial.as_ref().map(|x| x.late),
            com: r.com.as_ref().map(|c| (c.toe, c.lead)),
        }
    }

    fn thesis() -> Deflections {
        let row = |key: &str| TABLE_3_1_2_1.iter().find(|r| r.0 == key).expect("a row of the table").2;
        let (lead, toe, speed, up, lag) = (row("lead_cm"), row("toe_down_cm"), row("clubhead_speed"), row("max_toe_up_cm"), row("max_lag_cm"));
        let nine = Self::nine();
        Deflections {
            impact: nine.iter().enumerate().map(|(i, &gc)| (gc, (lead[i], toe[i]))).collect(),
            speed: speed.to_vec(),
            peaks: (0..9).map(|i| (up[i], lag[i])).collect(),
            radial: Some(THESIS_GRIP_LOADS),
            // The thesis plots the replays (Figs 3.2.3.1–2) but prints no value before impact.
            radial_late: None,
            com: Some((COM_TOE.1, COM_LEAD.1)),
        }
    }
}

fn size((lead, toe): (f64, f64)) -> f64 {
    lead.hypot(toe)
}

/// The seven conclusions of §4.7, their criteria and what each reading (and
/// the thesis's own numbers) gives.
pub(super) fn conclusions(report: &mut String, readings: &[ReadingResults]) {
    writeln!(report, "## The conclusions of §4.7\n").unwrap();
    writeln!(
        report,
        "Each conclusion is judged by the criterion in its row, the same for every reading; the last column applies it to the \
         thesis's own printed numbers. \"Deflection\" is the shaft's bend at impact, √(lead² + toe²).\n"
    )
    .unwrap();
    let names: Vec<String> = readings.iter().map(|r| format!("`{}`", r.name)).collect();
    writeln!(report, "| conclusion | criterion | {} | the thesis's numbers |", names.join(" | ")).unwrap();
    writeln!(report, "| --- | --- |{} --- |", " --- |".repeat(readings.len())).unwrap();
    let ours: Vec<Deflections> = readings.iter().map(Deflections::of).collect();
    let thesis = Deflections::thesis();
    let peak_pct = (100.0 * PEAK_TOLERANCE).round();
    let rows: [(&str, String, fn(&Deflections, &Deflections) -> Verdict); 7] = [
        ("(1) the model can model the shaft's behaviour", format!("every swing's largest toe-up and lag within {peak_pct} % of the thesis's"), conclusion_1),
        ("(2) tangential forces bend the shaft most in the first 90 %, at least as much as the radial force at impact", "§3.2.3 replay: deflection with the radial force removed ≥ with it alone, at 90 % of the downswing and at impact".into(), conclusion_2),
        ("(3) the radial force adds toe-down and lead at impact", "§3.2.3 replay: lead higher and toe lower with all loads than with the radial force removed".into(), conclusion_3),
        ("(4) shaft flexibility does not change clubhead speed", format!("clubhead speeds across the flexible clubs within {NO_INFLUENCE} m/s for every golfer"), conclusion_4),
        ("(5) every optimal swing is toe-down and lead at impact; deflection grows with swing speed", "the nine swings: lead > 0 and toe < 0; deflection slow < medium < fast with every club".into(), conclusion_5),
        ("(6) the less stiff the shaft, the more it is deflected at impact", "deflection flexible > regular > stiff for every golfer".into(), conclusion_6),
        ("(7) the clubhead's centre of mass changes its orientation in proportion", format!("§3.2.2: deflection monotonic in the offset, the reversed change {}–{} × the in-line one, both axes", PROPORTIONAL.0, PROPORTIONAL.1), conclusion_7),
    ];
    for (label, criterion, judge) in rows {
        let cells: Vec<String> = ours.iter().map(|d| judge(d, &thesis).cell()).collect();
        writeln!(report, "| {label} | {criterion} | {} | {} |", cells.join(" | "), judge(&thesis, &thesis).cell()).unwrap();
    }
    writeln!(report, "\nConclusion (7)'s second sentence, that the change comes from the radial force, is not tested here.\n").unwrap();
}

fn undecided(why: &str) -> Verdict {
    Verdict { holds: None, evidence: why.to_string() }
}

fn conclusion_1(d: &Deflections, thesis: &Deflections) -> Verdict {
    // Starts below every distance, so that the first sets it.
    let mut worst = (-1.0f64, String::new());
    for (i, (&(up, lag), &(t_up, t_lag))) in d.peaks.iter().zip(&thesis.peaks).enumerate() {
        for (ours, theirs, what) in [(up, t_up, "toe-up"), (lag, t_lag, "lag")] {
            let off = ((ours - theirs) / theirs).abs();
            if off.is_nan() || off > worst.0 {
                let (g, c) = d.impact[i].0;
                worst = (if off.is_nan() { f64::INFINITY } else { off }, format!("{g}/{c} {what} {} ({theirs:.2}) cm", cell(ours, 2)));
            }
        }
    }
    if worst.0.is_infinite() {
        return undecided(&format!("a swing has no value: {}", worst.1));
    }
    Verdict { holds: Some(worst.0 <= PEAK_TOLERANCE), evidence: format!("farthest {:.0} %, {}", 100.0 * worst.0, worst.1) }
}

fn conclusion_2(d: &Deflections, _: &Deflections) -> Verdict {
    let Some(at_impact) = d.radial else { return undecided("no replay") };
    let impact = (size(at_impact[1]), size(at_impact[2]));
    let late = d.radial_late.map(|l| (size(l[1]), size(l[2])));
    let impact_holds = impact.0 >= impact.1;
    let evidence = format!(
        "{}at impact {:.2} cm removed, {:.2} alone",
        late.map_or(String::new(), |l| format!("at 90 % {:.2} cm removed, {:.2} alone; ", l.0, l.1)),
        impact.0,
        impact.1
    );
    match late {
        Some(l) => Verdict { holds: Some(impact_holds && l.0 >= l.1), evidence },
        // Half the criterion: it can fail, not hold.
        None => Verdict { holds: if impact_holds { None } else { Some(false) }, evidence: evidence + "; no value at 90 %" },
    }
}

fn conclusion_3(d: &Deflections, _: &Deflections) -> Verdict {
    let Some(r) = d.radial else { return undecided("no replay") };
    let (all, removed) = (r[0], r[1]);
    Verdict {
        holds: Some(all.0 > removed.0 && all.1 < removed.1),
        evidence: format!("lead {:.2} cm (removed {:.2}), toe {:.2} cm (removed {:.2})", all.0, removed.0, all.1, removed.1),
    }
}

/// A conclusion about all nine swings cannot be judged when one is missing.
fn missing_swing(d: &Deflections) -> Option<Verdict> {
    let missing = d.impact.iter().zip(&d.speed).find(|((_, (lead, toe)), v)| lead.is_nan() || toe.is_nan() || v.is_nan());
    missing.map(|(((g, c), _), _)| undecided(&format!("no swing to measure for {g}/{c}")))
}

fn conclusion_4(d: &Deflections, _: &Deflections) -> Verdict {
    if let Some(v) = missing_swing(d) {
        return v;
    }
    let spreads: Vec<f64> = d.speed.chunks(3).map(spread).collect();
    let holds = spreads.iter().all(|s| *s <= NO_INFLUENCE);
    Verdict { holds: Some(holds), evidence: format!("spreads {} m/s", joined(spreads, 3)) }
}

fn conclusion_5(d: &Deflections, _: &Deflections) -> Verdict {
    if let Some(v) = missing_swing(d) {
        return v;
    }
    let signed = d.impact.iter().filter(|(_, (lead, toe))| *lead > 0.0 && *toe < 0.0).count();
    // Per club, the deflection of slow, medium, fast.
    let growing = (0..3).filter(|c| {
        let s: Vec<f64> = (0..3).map(|g| size(d.impact[3 * g + c].1)).collect();
        s[0] < s[1] && s[1] < s[2]
    });
    let growing = growing.count();
    Verdict { holds: Some(signed == 9 && growing == 3), evidence: format!("{signed} of 9 lead and toe-down; growing with speed for {growing} of 3 clubs") }
}

fn conclusion_6(d: &Deflections, _: &Deflections) -> Verdict {
    if let Some(v) = missing_swing(d) {
        return v;
    }
    let sizes: Vec<String> = d.impact.chunks(3).map(|g| joined(g.iter().map(|x| size(x.1)), 2)).collect();
    let ordered = d.impact.chunks(3).filter(|g| size(g[0].1) > size(g[1].1) && size(g[1].1) > size(g[2].1)).count();
    Verdict { holds: Some(ordered == 3), evidence: format!("{ordered} of 3 golfers; flexible / regular / stiff {} cm", sizes.join("; ")) }
}

fn conclusion_7(d: &Deflections, _: &Deflections) -> Verdict {
    let Some((toe, lead)) = d.com else { return undecided("no centre-of-mass experiment") };
    let judge = |v: [f64; 3]| {
        let (step_inline, step_reversed) = (v[1] - v[0], v[2] - v[0]);
        let ratio = step_reversed / step_inline;
        let monotonic = (v[1] - v[0]).signum() == (v[2] - v[1]).signum() && v[1] != v[0];
        (monotonic && ratio >= PROPORTIONAL.0 && ratio <= PROPORTIONAL.1, ratio)
    };
    let ((t_ok, t_ratio), (l_ok, l_ratio)) = (judge(toe), judge(lead));
    Verdict { holds: Some(t_ok && l_ok), evidence: format!("reversed ÷ in-line change: toe {t_ratio:.2}, lead {l_ratio:.2}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The thesis's own numbers, judged by the criteria: each conclusion the
    /// printed numbers can decide holds, so the criteria say what the thesis says.
    #[test]
    fn the_criteria_find_the_thesis_s_conclusions_in_its_own_numbers() {
        let t = Deflections::thesis();
        let verdicts = [conclusion_1(&t, &t), conclusion_2(&t, &t), conclusion_3(&t, &t), conclusion_4(&t, &t), conclusion_5(&t, &t), conclusion_6(&t, &t), conclusion_7(&t, &t)];
        let holds: Vec<Option<bool>> = verdicts.iter().map(|v| v.holds).collect();
        // (2) needs the replay at 90 % of the downswing, which the thesis only plots.
        assert_eq!(holds, [Some(true), None, Some(true), Some(true), Some(true), Some(true), Some(true)], "{:?}", verdicts.iter().map(|v| &v.evidence).collect::<Vec<_>>());
        assert!(verdicts[3].evidence.contains("0.070 / 0.080 / 0.020"), "{}", verdicts[3].evidence);
        assert!(verdicts[6].evidence.contains("toe 1.99, lead 2.21"), "{}", verdicts[6].evidence);
    }

    /// Each criterion fails on numbers that contradict its conclusion.
    #[test]
    fn each_criterion_rejects_numbers_that_contradict_it() {
        let t = Deflections::thesis();
        let mut d = Deflections::thesis();
        // A swing toe-up at impact, and the slow golfer's stiff club bent most.
        d.impact[2].1 = (7.0, 0.5);
        assert_eq!(conclusion_5(&d, &t).holds, Some(false));
        assert_eq!(conclusion_6(&d, &t).holds, Some(false));
        // The stiff club 0.3 m/s faster.
        d.speed[5] += 0.3;
        assert_eq!(conclusion_4(&d, &t).holds, Some(false));
        // A peak 40 % off, and one missing.
        d.peaks[4].0 *= 1.4;
        assert_eq!(conclusion_1(&d, &t).holds, Some(false));
        // A swing without a result decides nothing.
        d.peaks[4].0 = f64::NAN;
        assert_eq!(conclusion_1(&d, &t).holds, None);
        let mut gone = Deflections::thesis();
        gone.impact[0].1 = (f64::NAN, f64::NAN);
        gone.speed[0] = f64::NAN;
        for judge in [conclusion_4, conclusion_5, conclusion_6] {
            let v = judge(&gone, &t);
            assert_eq!((v.holds, v.evidence.as_str()), (None, "no swing to measure for slow/flexible"));
        }
        // The radial force reducing the lead; bending more alone, late in the swing.
        d.radial = Some([(4.0, -2.26), (4.72, -1.02), (1.22, -1.33)]);
        assert_eq!(conclusion_3(&d, &t).holds, Some(false));
        d.radial_late = Some([(3.0, -1.0), (0.5, 0.2), (2.5, -1.5)]);
        assert_eq!(conclusion_2(&d, &t).holds, Some(false));
        d.radial_late = Some([(3.0, -1.0), (2.5, -1.0), (0.5, 0.2)]);
        assert_eq!(conclusion_2(&d, &t).holds, Some(true));
        // The reversed centre of mass moving the lead as far as in-line does.
        d.com = Some((COM_TOE.1, [6.25, 3.97, 3.9]));
        assert_eq!(conclusion_7(&d, &t).holds, Some(false));
        d.com = None;
        assert_eq!(conclusion_7(&d, &t).holds, None);
    }
}
