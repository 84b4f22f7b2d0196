//! Scenario files (TOML): the whole experiment in one document — road, ego, VRU, goal, time,
//! planner, tracker and supervision settings. Every section and key has a documented
//! default (the paper's experiment), so a file states only what it changes; the committed
//! `scenarios/cyclist_overtake.toml` states every number anyway.
//!
//! Parsing reports every problem at once as [`Diagnostic`]s (the DSL's type, so the CLI and
//! the server show scenario and stakeholder errors alike): a TOML syntax error or an unknown
//! key with its line and column, and every out-of-range value with its dotted key, what is
//! wrong and what is allowed, pointed at the value in the file.

use serde::{Deserialize, Serialize};

use crate::decision::DecisionSettings;
use crate::noise::NoiseSettings;
use reasonable_base::geom::Aabb;
use reasonable_base::settings::{SettingError, Validator};
use reasonable_base::text::{Diagnostic, Severity};
use reasonable_control::MpcSettings;
use reasonable_control::reference::{FollowingSettings, SpeedProfileSettings};
use reasonable_drive::DriveSettings;
use reasonable_plan::{GoalRegion, PlannerSettings, PlanningMap};
use reasonable_sim::agent::{Agent, AgentKind, AgentSettings, MotionKind};
use reasonable_sim::road::{Road, RoadSettings};
use reasonable_sim::world::{EgoSettings, GoalSettings};
use reasonable_supervisor::trigger::ReplanPolicy;

/// Name and purpose of the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioInfo {
    pub name: String,
    pub description: String,
}

impl Default for ScenarioInfo {
    fn default() -> Self {
        // Every section's defaults are the paper's experiment, and so is the name.
        Self {
            name: "cyclist_overtake".to_owned(),
            description: "Follow or overtake a cyclist on a narrow two-way road (the paper's \
                          experiment)."
                .to_owned(),
        }
    }
}

/// Simulation time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSettings {
    /// Control and simulation step, s. Paper: 0.1.
    pub dt_s: f64,
    /// The run stops (end reason `time_limit`) at this simulated time, s.
    pub limit_s: f64,
}

impl Default for TimeSettings {
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            limit_s: 60.0,
        }
    }
}

impl TimeSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("dt_s", self.dt_s, 0.001, 1.0);
        v.check_range("limit_s", self.limit_s, 0.1, 3600.0);
        v.finish()
    }

    /// The number of steps the time limit allows.
    pub fn max_steps(&self) -> u64 {
        (self.limit_s / self.dt_s).round() as u64
    }
}

/// The human reasons-based supervision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionSettings {
    /// Whether a score below its threshold triggers a replan. Off = the paper's baseline
    /// controller (scores are still evaluated and recorded). `reasonable run --baseline`
    /// turns it off whatever the file says.
    pub enabled: bool,
    /// Stakeholder files, relative to the scenario file.
    pub stakeholders: Vec<String>,
    /// On a replan every agent's predicted occupancy becomes an obstacle for the planner
    /// (earlier files call it `vru_obstacle_on_replan`).
    #[serde(alias = "vru_obstacle_on_replan")]
    pub agents_as_obstacles_on_replan: bool,
    /// Anti-thrashing policy.
    pub policy: ReplanPolicy,
    /// How the response is chosen: the paper's single replan, or candidates judged by
    /// every stakeholder's predicted reasons.
    pub decision: DecisionSettings,
}

impl Default for SupervisionSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            stakeholders: vec![
                "../stakeholders/policymaker.reasons".to_owned(),
                "../stakeholders/cyclist.reasons".to_owned(),
                "../stakeholders/driver.reasons".to_owned(),
            ],
            agents_as_obstacles_on_replan: true,
            policy: ReplanPolicy::default(),
            decision: DecisionSettings::default(),
        }
    }
}

/// The most agents a scenario may hold.
pub const MAX_AGENTS: usize = 64;

/// The paper's single VRU as earlier scenario files wrote it (`[vru]`): one agent whose id is
/// `c1` for a cyclist and `p1` for a pedestrian.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LegacyVru {
    /// `cyclist` or `pedestrian`.
    pub kind: String,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_deg: f64,
    pub speed_kmh: f64,
    pub width_m: f64,
    pub length_m: f64,
    /// `constant_velocity` (the only motion `[vru]` had).
    pub motion: MotionKind,
    pub prediction_horizon_s: f64,
}

impl Default for LegacyVru {
    fn default() -> Self {
        let a = AgentSettings::default();
        let (width_m, length_m) = a.kind.default_size_m();
        Self {
            kind: a.kind.as_str().to_owned(),
            x_m: a.x_m,
            y_m: a.y_m,
            heading_deg: a.heading_deg,
            speed_kmh: a.speed_kmh,
            width_m,
            length_m,
            motion: MotionKind::ConstantVelocity,
            prediction_horizon_s: a.prediction_horizon_s,
        }
    }
}

impl LegacyVru {
    fn kind(&self) -> Option<AgentKind> {
        match self.kind.as_str() {
            "cyclist" => Some(AgentKind::Cyclist),
            "pedestrian" => Some(AgentKind::Pedestrian),
            _ => None,
        }
    }

    fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        if self.kind().is_none() {
            v.push(
                SettingError::new("kind", format!("`{}` is not a VRU kind", self.kind))
                    .with_allowed("cyclist, pedestrian (other kinds: use `[[agents]]`)"),
            );
        }
        if self.motion != MotionKind::ConstantVelocity {
            v.push(
                SettingError::new("motion", "`[vru]` moves at constant velocity")
                    .with_allowed("constant_velocity (routes: use `[[agents]]`)"),
            );
        }
        // The rest as an agent's (the same keys).
        v.errors
            .extend(self.agent_settings().validate().err().unwrap_or_default());
        v.finish()
    }

    fn agent_settings(&self) -> AgentSettings {
        let kind = self.kind().unwrap_or(AgentKind::Cyclist);
        AgentSettings {
            id: match kind {
                AgentKind::Pedestrian => "p1",
                _ => "c1",
            }
            .to_owned(),
            kind,
            x_m: self.x_m,
            y_m: self.y_m,
            heading_deg: self.heading_deg,
            speed_kmh: self.speed_kmh,
            width_m: Some(self.width_m),
            length_m: Some(self.length_m),
            motion: MotionKind::ConstantVelocity,
            route: Vec::new(),
            prediction_horizon_s: self.prediction_horizon_s,
        }
    }
}

/// A whole scenario. `Scenario::default()` is the paper's experiment.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub scenario: ScenarioInfo,
    pub time: TimeSettings,
    pub road: RoadSettings,
    pub ego: EgoSettings,
    /// The other road users (`[[agents]]`); left out: the paper's cyclist; `agents = []`:
    /// none. Read through [`Scenario::agents`].
    pub agents: Option<Vec<AgentSettings>>,
    /// The single VRU of earlier files (`[vru]`), read as one agent; not with `[[agents]]`.
    pub vru: Option<LegacyVru>,
    pub goal: GoalSettings,
    pub planner: PlannerSettings,
    pub speed_profile: SpeedProfileSettings,
    pub following: FollowingSettings,
    pub mpc: MpcSettings,
    pub supervision: SupervisionSettings,
    /// Perception noise and random changes of the agents' motion, with their seed
    /// (`[noise]`); left out: none, the run is deterministic as declared.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSettings>,
}

/// Diagnostic codes of scenario files (the DSL uses `E0xxx`).
pub const CODE_SYNTAX: &str = "S0001";
pub const CODE_SCHEMA: &str = "S0002";
pub const CODE_RANGE: &str = "S0003";

impl Scenario {
    /// Parses and validates a scenario file; `file` is the name shown in diagnostics.
    pub fn parse(file: &str, text: &str) -> Result<Scenario, Vec<Diagnostic>> {
        let scenario: Scenario = match toml::from_str(text) {
            Ok(s) => s,
            Err(e) => {
                let span = e.span().unwrap_or(0..0);
                let code = if toml::de::DeTable::parse(text).is_ok() {
                    CODE_SCHEMA
                } else {
                    CODE_SYNTAX
                };
                return Err(vec![diagnostic(
                    file,
                    text,
                    code,
                    span,
                    e.message().to_owned(),
                    None,
                )]);
            }
        };
        match scenario.validate() {
            Ok(()) => Ok(scenario),
            Err(errors) => {
                let table = toml::de::DeTable::parse(text).ok();
                Err(errors
                    .into_iter()
                    .map(|e| {
                        let span = table
                            .as_ref()
                            .and_then(|t| span_of_key(t.get_ref(), &e.key))
                            .unwrap_or(0..0);
                        let hint = e.allowed.as_ref().map(|a| format!("allowed: {a}"));
                        diagnostic(
                            file,
                            text,
                            CODE_RANGE,
                            span,
                            format!("`{}`: {}", e.key, e.message),
                            hint,
                        )
                    })
                    .collect())
            }
        }
    }

    /// Every invalid setting, with its dotted key (`mpc.weights.heading`).
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        let mut section = |name: &str, r: Result<(), Vec<SettingError>>| {
            if let Err(errors) = r {
                v.extend_prefixed(name, errors);
            }
        };
        section("time", self.time.validate());
        section("road", self.road.validate());
        section("ego", self.ego.validate());
        section("goal", self.goal.validate());
        section("planner", self.planner.validate());
        section("speed_profile", self.speed_profile.validate());
        section("following", self.following.validate());
        section("mpc", self.mpc.validate());
        section("supervision.policy", self.supervision.policy.validate());
        section("supervision.decision", self.supervision.decision.validate());
        if let Some(noise) = &self.noise {
            section("noise", noise.validate());
        }
        match (&self.agents, &self.vru) {
            (Some(_), Some(_)) => v.push(
                SettingError::new("vru", "`[vru]` and `[[agents]]` are both given")
                    .with_allowed("one of them: `[[agents]]` (any number), or `[vru]` (one)"),
            ),
            (None, Some(vru)) => {
                if let Err(errors) = vru.validate() {
                    v.extend_prefixed("vru", errors);
                }
            }
            (Some(agents), None) => {
                if agents.len() > MAX_AGENTS {
                    v.push(
                        SettingError::new("agents", format!("{} agents", agents.len()))
                            .with_allowed(format!("at most {MAX_AGENTS}")),
                    );
                }
                for (i, a) in agents.iter().enumerate() {
                    if let Err(errors) = a.validate() {
                        v.extend_prefixed(&format!("agents[{i}]"), errors);
                    }
                    if agents[..i].iter().any(|b| b.id == a.id) {
                        v.push(
                            SettingError::new(
                                format!("agents[{i}].id"),
                                format!("`{}` twice", a.id),
                            )
                            .with_allowed("an id used by no other agent"),
                        );
                    }
                }
            }
            (None, None) => {}
        }
        if self.planner.goal_heading_margin_deg >= self.goal.heading_tolerance_deg {
            v.push(
                SettingError::new(
                    "planner.goal_heading_margin_deg",
                    format!(
                        "{} leaves the planner no heading tolerance (the goal's is {})",
                        self.planner.goal_heading_margin_deg, self.goal.heading_tolerance_deg
                    ),
                )
                .with_allowed("less than goal.heading_tolerance_deg"),
            );
        }
        let shortest_side_m = self.goal.region_width_m.min(self.goal.region_length_m);
        if 2.0 * self.planner.goal_margin_m >= shortest_side_m {
            v.push(
                SettingError::new(
                    "planner.goal_margin_m",
                    format!(
                        "{} m on each side leaves nothing of a goal region {} m across",
                        self.planner.goal_margin_m, shortest_side_m
                    ),
                )
                .with_allowed("less than half the goal region's width and length"),
            );
        }
        if self.ego.vehicle.reference_ahead_of_rear_axle_m != 0.0 {
            // The planner's paths, the collision model and the signals are all defined at the
            // rear axle (the paper's reference point).
            v.push(
                SettingError::new(
                    "ego.vehicle.reference_ahead_of_rear_axle_m",
                    "a scenario's reference point must be the rear axle",
                )
                .with_allowed("0"),
            );
        }
        v.finish()
    }

    pub fn road(&self) -> Road {
        Road::new(self.road.clone())
    }

    /// The other road users' settings, in the file's order: `[[agents]]`, or `[vru]` as one
    /// agent, or (neither given) the paper's cyclist.
    pub fn agent_settings(&self) -> Vec<AgentSettings> {
        match (&self.agents, &self.vru) {
            (Some(agents), _) => agents.clone(),
            (None, Some(vru)) => vec![vru.agent_settings()],
            (None, None) => vec![AgentSettings::default()],
        }
    }

    /// The other road users, ready to simulate (the scenario must be valid).
    pub fn agents(&self) -> Vec<Agent> {
        self.agent_settings()
            .iter()
            .map(AgentSettings::agent)
            .collect()
    }

    /// The planner's view of the road: drivable carriageway, pavements, the oncoming lanes as
    /// the traffic-rule region, and search bounds covering the start, the road and the goal.
    pub fn planning_map(&self) -> PlanningMap {
        let road = self.road();
        let (min_x, max_x) = road.drivable_x_m();
        let (road_min_y, road_max_y) = road.y_range_m();
        let goal = self.goal.region_bounds();
        let margin_m = 10.0;
        let min_y = road_min_y.min(self.ego.y_m).min(goal.min_y_m) - margin_m;
        let max_y = road_max_y.max(self.ego.y_m).max(goal.max_y_m) + margin_m;
        let clip = |b: Aabb| Aabb {
            min_y_m: min_y,
            max_y_m: max_y,
            ..b
        };
        PlanningMap {
            drivable_min_x_m: min_x,
            drivable_max_x_m: max_x,
            search_min_y_m: min_y,
            search_max_y_m: max_y,
            non_drivable: road.pavements().into_iter().map(clip).collect(),
            traffic_rule_regions: vec![clip(road.oncoming_lanes())],
        }
    }

    /// The ego's driving stack's settings: the planner, tracker and reference sections, and
    /// the planner's map and goal.
    pub fn drive_settings(&self) -> DriveSettings {
        DriveSettings {
            planner: self.planner.clone(),
            mpc: self.mpc.clone(),
            speed_profile: self.speed_profile.clone(),
            following: self.following.clone(),
            map: self.planning_map(),
            goal_region: self.goal_region(),
            goal_position: self.goal.pose().position(),
        }
    }

    /// The goal as the planner aims for it: the run's region shrunk by
    /// `planner.goal_margin_m` on every side, the heading tolerance tightened by
    /// `planner.goal_heading_margin_deg` (both validated to leave some), so that the tracking
    /// error at the end of a path still leaves the car inside the run's goal.
    pub fn goal_region(&self) -> GoalRegion {
        let tolerance_deg = self.goal.heading_tolerance_deg - self.planner.goal_heading_margin_deg;
        let b = self.goal.region_bounds();
        let m = self.planner.goal_margin_m;
        GoalRegion {
            area: Aabb {
                min_x_m: b.min_x_m + m,
                max_x_m: (b.max_x_m - m).max(b.min_x_m + m),
                min_y_m: b.min_y_m + m,
                max_y_m: (b.max_y_m - m).max(b.min_y_m + m),
            },
            heading_rad: self.goal.pose().heading_rad,
            heading_tolerance_rad: tolerance_deg.max(0.0).to_radians(),
        }
    }
}

fn diagnostic(
    file: &str,
    text: &str,
    code: &str,
    span: std::ops::Range<usize>,
    message: String,
    hint: Option<String>,
) -> Diagnostic {
    Diagnostic {
        hint,
        ..Diagnostic::at(Severity::Error, code, file, text, span, message)
    }
}

/// The span of the value at a dotted key (`mpc.weights.heading`, `vehicle.offsets[1]`), or
/// of the nearest enclosing table that is written in the file.
fn span_of_key(table: &toml::de::DeTable<'_>, key: &str) -> Option<std::ops::Range<usize>> {
    use toml::de::DeValue;
    let mut current = table;
    let mut found = None;
    for part in key.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((name, rest)) => (name, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let (_, value) = current.iter().find(|(k, _)| k.get_ref().as_ref() == name)?;
        found = Some(value.span());
        // An indexed key: the element of an array (of tables, `[[agents]]`, or of values).
        let value = match (value.get_ref(), index) {
            (DeValue::Array(items), Some(i)) => match items.get(i) {
                Some(item) => {
                    found = Some(item.span());
                    item
                }
                None => break,
            },
            _ => value,
        };
        match value.get_ref() {
            DeValue::Table(t) => current = t,
            _ => break,
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_paper_experiment_with_its_defaults() {
        let s = Scenario::parse("empty.toml", "").expect("defaults are valid");
        assert_eq!(s, Scenario::default());
        assert_eq!(s.time.max_steps(), 600);
        let map = s.planning_map();
        assert_eq!((map.drivable_min_x_m, map.drivable_max_x_m), (-4.0, 4.0));
        assert_eq!(map.traffic_rule_regions[0].max_x_m, 0.0);
        // The planner aims 0.25 m inside the goal region and 4 degrees inside the run's
        // 11.25 (the defaults; the paper's experiment states 0 for both).
        let goal = s.goal_region();
        assert_eq!((goal.area.min_y_m, goal.area.max_y_m), (20.5, 23.5));
        assert_eq!((goal.area.min_x_m, goal.area.max_x_m), (1.25, 2.75));
        assert!((goal.heading_tolerance_rad - 7.25_f64.to_radians()).abs() < 1e-12);
        let paper = Scenario::parse(
            "p.toml",
            "[planner]\ngoal_heading_margin_deg = 0.0\ngoal_margin_m = 0.0\n",
        )
        .expect("valid");
        let goal = paper.goal_region();
        assert_eq!((goal.area.min_y_m, goal.area.max_y_m), (20.25, 23.75));
        assert_eq!(goal.heading_tolerance_rad, std::f64::consts::PI / 16.0);
        let too_much = Scenario::parse("m.toml", "[planner]\ngoal_heading_margin_deg = 11.25\n");
        let errors = too_much.expect_err("no tolerance left");
        assert!(
            errors
                .iter()
                .any(|e| e.message.contains("planner.goal_heading_margin_deg")),
            "{errors:?}"
        );
    }

    #[test]
    fn syntax_and_unknown_keys_point_at_the_line() {
        let errors =
            Scenario::parse("bad.toml", "[time]\ndt_s = = 0.1\n").expect_err("invalid scenario");
        assert_eq!(errors.len(), 1);
        assert_eq!((errors[0].line, errors[0].code.as_str()), (2, CODE_SYNTAX));
        let errors = Scenario::parse("bad.toml", "[road]\nlane_widht_m = 3.5\n")
            .expect_err("invalid scenario");
        assert_eq!(
            (errors[0].line, errors[0].column, errors[0].code.as_str()),
            (2, 1, CODE_SCHEMA)
        );
        assert!(
            errors[0].message.contains("lane_widht_m"),
            "{}",
            errors[0].message
        );
    }

    #[test]
    fn every_range_error_is_reported_at_its_value() {
        let text =
            "[time]\ndt_s = 0.0\n\n[mpc]\nhorizon_steps = 0\n[mpc.weights]\nheading = -1.0\n";
        let errors = Scenario::parse("bad.toml", text).expect_err("invalid scenario");
        let found: Vec<_> = errors.iter().map(|e| (e.line, e.column)).collect();
        assert_eq!(found, [(2, 8), (5, 17), (7, 11)], "{errors:#?}");
        assert!(errors[0].message.starts_with("`time.dt_s`"));
        assert_eq!(errors[0].hint.as_deref(), Some("allowed: 0.001 ..= 1"));
    }
}
