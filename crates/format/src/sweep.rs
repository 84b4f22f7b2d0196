//! A sweep's rows (`runs.jsonl` of `reasonable sweep`, and the source of its CSV and
//! Parquet tables): one run's inputs and outcome each. Read by `sweep merge` and by anyone's
//! scripts; the table's columns are named after these fields.

use serde::{Deserialize, Serialize};

/// A swept value: what the run's override says and the table records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum InputValue {
    Number(f64),
    Bool(bool),
    Text(String),
}

impl InputValue {
    /// The value as an override's text, with `unit` after a number (`8.3 s`).
    pub fn override_text(&self, unit: &str) -> String {
        let text = match self {
            InputValue::Number(f) => format!("{f}"),
            InputValue::Bool(b) => b.to_string(),
            InputValue::Text(s) => s.clone(),
        };
        if unit.is_empty() {
            text
        } else {
            format!("{text} {unit}")
        }
    }
}

/// One run's inputs and outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    pub run: u64,
    pub point: u64,
    pub mode: String,
    pub repetition: u64,
    pub seed: u64,
    /// The `noise.seed` the run was made with (a stochastic scenario: the scenario's seed +
    /// the repetition); `None`: a deterministic run.
    #[serde(default)]
    pub noise_seed: Option<u64>,
    /// The swept keys' values, in the design's key order.
    pub inputs: Vec<(String, InputValue)>,
    pub end: String,
    pub reached_goal: bool,
    pub time_to_goal_s: Option<f64>,
    pub collision: bool,
    pub off_road: bool,
    pub simulated_s: f64,
    pub replans: u64,
    pub first_replan_stakeholder: Option<String>,
    pub first_replan_t_s: Option<f64>,
    /// Each stakeholder's least score (`None`: not a number).
    pub min_score: Vec<(String, Option<f64>)>,
    /// The least body clearance to any agent, m, and that agent.
    pub min_clearance_m: Option<f64>,
    pub min_clearance_agent: Option<String>,
    pub max_oncoming_intrusion_m: f64,
    /// Wall-clock seconds of the run (the only column that differs between two sweeps of the
    /// same design).
    pub wall_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_reads_back_as_the_bytes_it_was_written_as() {
        let line = r#"{"run":3,"point":1,"mode":"supervised","repetition":0,"seed":7,"noise_seed":null,"inputs":[["supervision.threshold.driver",0.45],["planner.allow_oncoming",true],["scenario","a"]],"end":"goal","reached_goal":true,"time_to_goal_s":18.4,"collision":false,"off_road":false,"simulated_s":18.4,"replans":1,"first_replan_stakeholder":"driver","first_replan_t_s":11.7,"min_score":[["driver",0.31],["cyclist[c1]",null]],"min_clearance_m":0.5,"min_clearance_agent":"c1","max_oncoming_intrusion_m":1.25,"wall_s":0.061}"#;
        let row: SweepRow = serde_json::from_str(line).expect("a row");
        assert_eq!(row.inputs[0].1, InputValue::Number(0.45));
        assert_eq!(row.inputs[1].1, InputValue::Bool(true));
        assert_eq!(row.inputs[1].1.override_text(""), "true");
        assert_eq!(InputValue::Number(8.3).override_text("s"), "8.3 s");
        assert_eq!(row.min_score[1].1, None);
        assert_eq!(serde_json::to_string(&row).expect("written"), line);
    }
}
