//! "Why (not)?" at a recorded step of a run: [`reasonable_supervisor::explain`] answers from
//! what the step recorded; this reads it from a [`StepRecord`].

use reasonable_dsl::Program;
use reasonable_supervisor::explain::{Explain, RecordedStep};
use reasonable_supervisor::explanation::{Explanation, NamedValues};

use crate::records::StepRecord;
use crate::signals::agent_refs;

/// Explains `record`, a step of a run of `program` with time step `dt_s`, projecting "if
/// nothing changed" up to `horizon_s` ahead ([`reasonable_supervisor::explain::explain_step`]).
/// `replan` is the replan recorded at this step, if there was one: its sentence is the answer.
pub fn explain_step(
    program: &Program,
    record: &StepRecord,
    replan: Option<&Explanation>,
    dt_s: f64,
    horizon_s: f64,
) -> Explain {
    let agents = agent_refs(record.agents.iter().map(|a| (a.id.as_str(), a.kind)));
    let agent_signals: Vec<&NamedValues> = record.agents.iter().map(|a| &a.signals).collect();
    let recorded = RecordedStep {
        step: record.step,
        t_s: record.t_s,
        decision: record.decision,
        agents: &agents,
        signals: &record.signals,
        agent_signals: &agent_signals,
        stakeholders: &record.stakeholders,
    };
    reasonable_supervisor::explain::explain_step(program, &recorded, replan, dt_s, horizon_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::defaults;
    use crate::episode::Episode;
    use reasonable_dsl::Vocabulary;
    use reasonable_dsl::compile;
    use reasonable_supervisor::Mode;
    use reasonable_supervisor::trigger::{Decision, HeldBack};

    fn paper_run(mode: Mode) -> (Program, Vec<StepRecord>) {
        let program = compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
            .program
            .expect("the paper's stakeholders compile");
        let scenario = defaults::scenario().expect("the embedded scenario parses");
        let mut episode = Episode::new(scenario, Some(program.clone()), mode).expect("valid");
        let mut records = Vec::new();
        episode.run(|o| records.push(o.record.clone()));
        (program, records)
    }

    #[test]
    fn before_the_trigger_the_driver_is_nearest_and_projected_to_cross_on_time() {
        let (program, records) = paper_run(Mode::Supervised);
        let at_8 = records
            .iter()
            .find(|r| (r.t_s - 8.0).abs() < 1e-9)
            .expect("a step at 8 s");
        let e = explain_step(&program, at_8, None, 0.1, 30.0);
        let w = e.why_not.as_ref().expect("every score aligned at 8 s");
        assert_eq!(w.nearest, "driver");
        assert!(
            (w.margin - 0.3).abs() < 1e-12,
            "driver at 1.0 against 0.7: {}",
            w.margin
        );
        // Following is frozen, t_behind = 8.1 s keeps counting: it passes 11.783 s after
        // 37 more steps, at 11.7 s, the time the run really replanned.
        let cross = w.would_cross_at_s.expect("the driver would cross");
        assert!((cross - 11.7).abs() < 1e-9, "{cross}");
        assert!(
            e.sentence.contains("The driver is nearest, 0.30 above it"),
            "{}",
            e.sentence
        );
        let replan = records
            .iter()
            .find(|r| r.decision == Decision::Replan)
            .expect("a replan");
        assert!((replan.t_s - cross).abs() < 1e-9);
    }

    #[test]
    fn after_the_trigger_the_explanation_says_the_supervisor_is_disarmed() {
        let (program, records) = paper_run(Mode::Supervised);
        let held = records
            .iter()
            .find(|r| {
                matches!(
                    r.decision,
                    Decision::Held {
                        because: HeldBack::Disarmed
                    }
                )
            })
            .expect("a held step after the replan");
        let e = explain_step(&program, held, None, 0.1, 30.0);
        assert!(e.why_not.is_none());
        assert!(
            e.sentence.contains("waits for every score to recover"),
            "{}",
            e.sentence
        );
        let (program, records) = paper_run(Mode::Baseline);
        let late = records
            .iter()
            .rev()
            .find(|r| r.t_s < 20.0)
            .expect("a step before 20 s");
        let e = explain_step(&program, late, None, 0.1, 30.0);
        assert!(e.sentence.contains("baseline run"), "{}", e.sentence);
        assert!(e.stakeholders.iter().any(|s| s.name == "driver" && s.below));
    }
}
