//! What the run figures draw, taken from the public records. The command line reads them as
//! JSON lines and the service has them as views; a view is turned into the same JSON value
//! its file line holds (`serde_json` writes and reads an `f64` back exactly, and a
//! non-number as `null` either way), so both go through [`RunBuilder::step_json`] and give
//! the same figure.

use reasonable_episode::scenario::Scenario;
use reasonable_format::records::{ReplanView, StepView};
use serde_json::Value;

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

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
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

    /// The next step, as one line of `steps.jsonl`.
    pub fn step_json(&mut self, s: &Value) {
        let run = &mut self.run;
        let t = num(&s["t_s"]);
        let e = &s["ego"];
        run.ego
            .push((t, num(&e["x_m"]), num(&e["y_m"]), num(&e["speed_mps"])));
        for a in s["agents"].as_array().into_iter().flatten() {
            let id = a["id"].as_str().unwrap_or_default();
            let i = match run.agents.iter().position(|(n, _)| n == id) {
                Some(i) => i,
                None => {
                    run.agents.push((id.to_owned(), Vec::new()));
                    run.agents.len() - 1
                }
            };
            run.agents[i].1.push((num(&a["x_m"]), num(&a["y_m"])));
        }
        for st in s["stakeholders"].as_array().into_iter().flatten() {
            let name = st["name"].as_str().unwrap_or_default();
            let i = match run.scores.iter().position(|(n, _, _)| n == name) {
                Some(i) => i,
                None => {
                    run.scores
                        .push((name.to_owned(), num(&st["threshold"]), Vec::new()));
                    run.scores.len() - 1
                }
            };
            run.scores[i].2.push((t, num(&st["score"])));
        }
    }

    /// The next step, as the service holds it.
    pub fn step(&mut self, view: &StepView) {
        // Serialising a view cannot fail (string keys, no maps of other keys).
        self.step_json(&serde_json::to_value(view).unwrap_or(Value::Null));
    }

    /// A replan, as one line of `replans.jsonl`, after the steps. A replan of a step not
    /// (yet) given is left out: an unfinished run is drawn as far as its steps go.
    pub fn replan_json(&mut self, r: &Value) {
        let step = r["step"].as_u64().unwrap_or(u64::MAX);
        let Some(&(_, x, y, _)) = usize::try_from(step).ok().and_then(|i| self.run.ego.get(i))
        else {
            return;
        };
        self.run.replans.push(Replan {
            index: r["index"].as_u64().unwrap_or_default(),
            t_s: num(&r["t_s"]),
            stakeholder: r["stakeholder"].as_str().unwrap_or_default().to_owned(),
            at: (x, y),
            new_path: r["new_path"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|p| (num(&p[0]), num(&p[1])))
                .collect(),
        });
    }

    /// A replan, as the service holds it.
    pub fn replan(&mut self, view: &ReplanView) {
        self.replan_json(&serde_json::to_value(view).unwrap_or(Value::Null));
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
