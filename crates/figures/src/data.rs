//! What the run figures draw, taken from the public records as the format crate types them:
//! the command line reads its files' lines into those types and the service holds them, so
//! both go through [`RunBuilder::step`] and give the same figure.

use reasonable_episode::scenario::Scenario;
use reasonable_format::records::{ReplanView, StepView};

use crate::FigureError;

/// One run as the figures need it.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The run's name in legends: its mode (`supervised`, `baseline`) unless told otherwise.
    pub label: String,
    /// The ego at each step: (t s, x m, y m, speed m/s).
    pub ego: Vec<(f64, f64, f64, f64)>,
    /// Each agent: its id and its (x m, y m) at each step, in order of appearance.
    pub agents: Vec<(String, Vec<(f64, f64)>)>,
    /// Each stakeholder's scores, in order of appearance.
    pub scores: Vec<Scores>,
    /// Each replan, in order.
    pub replans: Vec<Replan>,
}

/// A stakeholder's name, its threshold and its (t s, score) at each step.
pub type Scores = (String, f64, Vec<(f64, f64)>);

/// A replan as drawn: its number, time, stakeholder, the ego's position then, the new path.
#[derive(Debug, Clone, PartialEq)]
pub struct Replan {
    pub index: u64,
    pub t_s: f64,
    pub stakeholder: String,
    /// The ego's (x m, y m) at the replan's step.
    pub at: (f64, f64),
    /// The new plan's (x m, y m) points.
    pub new_path: Vec<(f64, f64)>,
}

/// Builds a [`Run`] from its step records, in order, then its replans.
#[derive(Debug, Clone)]
pub struct RunBuilder {
    run: Run,
}

impl RunBuilder {
    pub fn new(label: impl Into<String>) -> Self {
        RunBuilder {
            run: Run {
                label: label.into(),
                ego: Vec::new(),
                agents: Vec::new(),
                scores: Vec::new(),
                replans: Vec::new(),
            },
        }
    }

    /// The next step: a line of `steps.jsonl` read through the format, or a view the
    /// service holds.
    pub fn step(&mut self, view: &StepView) {
        let run = &mut self.run;
        let t = view.t_s;
        let e = &view.ego;
        run.ego.push((t, e.x_m, e.y_m, e.speed_mps));
        for a in &view.agents {
            let i = match run.agents.iter().position(|(n, _)| *n == a.id) {
                Some(i) => i,
                None => {
                    run.agents.push((a.id.clone(), Vec::new()));
                    run.agents.len() - 1
                }
            };
            run.agents[i].1.push((a.x_m, a.y_m));
        }
        for st in &view.stakeholders {
            let i = match run.scores.iter().position(|(n, _, _)| *n == st.name) {
                Some(i) => i,
                None => {
                    run.scores.push((st.name.clone(), st.threshold, Vec::new()));
                    run.scores.len() - 1
                }
            };
            run.scores[i].2.push((t, st.score));
        }
    }

    /// A replan, after the steps. A replan of a step not (yet) given is left out: an
    /// unfinished run is drawn as far as its steps go.
    pub fn replan(&mut self, view: &ReplanView) {
        let Some(&(_, x, y, _)) = usize::try_from(view.step)
            .ok()
            .and_then(|i| self.run.ego.get(i))
        else {
            return;
        };
        self.run.replans.push(Replan {
            index: u64::from(view.index),
            t_s: view.t_s,
            stakeholder: view.reason.stakeholder.clone(),
            at: (x, y),
            new_path: view.new_path.iter().map(|&[x, y]| (x, y)).collect(),
        });
    }

    /// The run, or an error when it has no step to draw.
    pub fn finish(self) -> Result<Run, FigureError> {
        if self.run.ego.is_empty() {
            return Err(FigureError::new("the run has no step to draw"));
        }
        Ok(self.run)
    }
}

/// What the top view needs of the road, in metres: the road's extent along (y) and across
/// (x), the pavements, the centre line and the lanes.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadView {
    pub y_range_m: (f64, f64),
    pub drivable_x_m: (f64, f64),
    pub pavement_width_m: f64,
    pub centre_line_x_m: f64,
    pub lane_width_m: f64,
}

impl RoadView {
    /// The road of `scenario`.
    pub fn of(scenario: &Scenario) -> RoadView {
        let built = scenario.road();
        RoadView {
            y_range_m: built.y_range_m(),
            drivable_x_m: built.drivable_x_m(),
            pavement_width_m: scenario.road.pavement_width_m,
            centre_line_x_m: built.centre_line_x_m(),
            lane_width_m: scenario.road.lane_width_m,
        }
    }
}
