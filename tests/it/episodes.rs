//! Closed-loop runs for the tests, recorded in memory: a scenario, stakeholders and a mode in,
//! every step, replan and the summary out; and the readers of a step's values.

use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_episode::defaults;
use reasonable_episode::episode::Episode;
use reasonable_episode::records::{ReplanRecord, StepRecord, Summary};
use reasonable_episode::scenario::Scenario;
use reasonable_supervisor::Mode;

pub(crate) struct Run {
    pub(crate) steps: Vec<StepRecord>,
    pub(crate) replans: Vec<ReplanRecord>,
    pub(crate) summary: Summary,
}

/// The paper's three stakeholders, as embedded in the binary.
pub(crate) fn paper_program() -> Program {
    compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
        .program
        .expect("the paper's stakeholders compile")
}

/// Runs `scenario_toml` (named `name` in diagnostics) to its end.
pub(crate) fn run(name: &str, scenario_toml: &str, program: Program, mode: Mode) -> Run {
    let scenario = Scenario::parse(name, scenario_toml).expect("the scenario parses");
    let mut episode = Episode::new(scenario, Some(program), mode).expect("the scenario is valid");
    let (mut steps, mut replans) = (Vec::new(), Vec::new());
    let summary = episode
        .run(|o| {
            steps.push(o.record.clone());
            replans.extend(o.replan.clone());
        })
        .expect("the run ends");
    Run {
        steps,
        replans,
        summary,
    }
}

/// An ego signal recorded at this step.
pub(crate) fn signal(r: &StepRecord, name: &str) -> f64 {
    r.signals
        .get(name)
        .unwrap_or_else(|| panic!("signal {name} recorded"))
}

/// Agent `id`'s signal `name` at this step.
pub(crate) fn agent_signal(r: &StepRecord, id: &str, name: &str) -> f64 {
    r.agents
        .iter()
        .find(|a| a.id == id)
        .and_then(|a| a.signals.get(name))
        .unwrap_or_else(|| panic!("agent {id}'s signal {name} recorded"))
}
