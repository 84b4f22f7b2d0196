//! The step records as a table (`steps.csv`): one row per step, one column per scalar, for
//! spreadsheets and data frames.

use reasonable_episode::records::StepRecord;

use crate::records::{DecisionView, SolverStatusView};

/// The step records as CSV: one row per step, one column per scalar, with a header. The
/// column set follows the first record (every record of a run has the same stakeholders):
/// `step, t_s, x_m, y_m, heading_rad, speed_mps, accel_mps2, steer_rad`, per agent
/// `agent.<id>.kind, .x_m, .y_m, .heading_rad, .speed_mps` and `agent.<id>.<signal>` for every
/// agent signal, every ego signal, then per stakeholder `score.<s>`, `term.<s>.<t>`,
/// `timer.<s>.<a>`, then
/// `decision, solver_status, solver_iterations, fallback, path, progress_m,
/// lateral_error_m, stop_at_m, conflict_predicted`. Numbers are written in Rust's shortest
/// round-trip form, so the same run gives the same bytes.
pub fn steps_csv(records: &[StepRecord]) -> String {
    let Some(first) = records.first() else {
        return String::new();
    };
    let mut out = csv::WriterBuilder::new()
        .flexible(true)
        .from_writer(Vec::new());
    let mut header: Vec<String> = [
        "step",
        "t_s",
        "x_m",
        "y_m",
        "heading_rad",
        "speed_mps",
        "accel_mps2",
        "steer_rad",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    for a in &first.agents {
        for column in ["kind", "x_m", "y_m", "heading_rad", "speed_mps"] {
            header.push(format!("agent.{}.{column}", a.id));
        }
        header.extend(a.signals.iter().map(|(n, _)| format!("agent.{}.{n}", a.id)));
    }
    header.extend(first.signals.iter().map(|(n, _)| n.to_owned()));
    for s in &first.stakeholders {
        header.push(format!("score.{}", s.name));
        header.extend(s.terms.iter().map(|(t, _)| format!("term.{}.{t}", s.name)));
        header.extend(
            s.accumulators
                .iter()
                .map(|(a, _)| format!("timer.{}.{a}", s.name)),
        );
    }
    header.extend(
        [
            "decision",
            "solver_status",
            "solver_iterations",
            "fallback",
            "path",
            "progress_m",
            "lateral_error_m",
            "stop_at_m",
            "conflict_predicted",
        ]
        .iter()
        .map(|s| (*s).to_owned()),
    );
    // Writing to a Vec cannot fail (and `flexible` accepts rows of any length).
    let _ = out.write_record(&header);
    for r in records {
        let mut row: Vec<String> = vec![
            r.step.to_string(),
            r.t_s.to_string(),
            r.ego.x_m.to_string(),
            r.ego.y_m.to_string(),
            r.ego.heading_rad.to_string(),
            r.ego.speed_mps.to_string(),
            r.input.accel_mps2.to_string(),
            r.input.steer_rad.to_string(),
        ];
        for a in &r.agents {
            row.push(a.kind.as_str().to_owned());
            row.extend([a.x_m, a.y_m, a.heading_rad, a.speed_mps].map(|v| v.to_string()));
            row.extend(a.signals.iter().map(|(_, v)| v.to_string()));
        }
        row.extend(r.signals.iter().map(|(_, v)| v.to_string()));
        for s in &r.stakeholders {
            row.push(s.score.to_string());
            row.extend(s.terms.iter().map(|(_, v)| v.to_string()));
            row.extend(s.accumulators.iter().map(|(_, v)| v.to_string()));
        }
        row.push(DecisionView::from(r.decision).as_str().to_owned());
        row.push(SolverStatusView::from(r.solver.status).as_str().to_owned());
        row.push(r.solver.iterations.to_string());
        row.push(r.solver.fallback.to_string());
        row.push(r.reference.path.to_string());
        row.push(r.reference.progress_m.to_string());
        row.push(r.reference.lateral_error_m.to_string());
        row.push(r.reference.stop_at_m.to_string());
        row.push(r.reference.conflict_predicted.to_string());
        let _ = out.write_record(&row);
    }
    let bytes = out.into_inner().unwrap_or_default();
    String::from_utf8(bytes).unwrap_or_default()
}
