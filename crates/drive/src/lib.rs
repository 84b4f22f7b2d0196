//! The ego's driving stack: the path it follows and how it got it (A* over motion primitives,
//! [`reasonable_plan`]), the reference laid along that path each step and the MPC that tracks
//! it ([`reasonable_control`]), and what any driver does on its own: change to a free lane when
//! held up, plan again after waiting for a gap. It knows nothing of stakeholders, reasons or
//! records: the closed loop (`reasonable-episode`) asks it to plan, adopts what it returns and
//! records what it did.

use reasonable_base::geom::{Aabb, Point};
use reasonable_base::settings::SettingError;
use reasonable_control::reference::{
    AgentView, FollowingSettings, OncomingLanes, ReferenceBuilder, ReferenceInfo,
    SpeedProfileSettings,
};
use reasonable_control::{Mpc, MpcOutcome, MpcSettings, ReferencePoint};
use reasonable_plan::{
    CostBreakdown, CostWeights, GoalRegion, Obstacle, Path, PlanOutcome, PlanRequest, PlanStatus,
    Planner, PlannerSettings, PlanningMap, TimingModel,
};
use reasonable_sim::agent::{Motion, Travel};
use reasonable_sim::world::World;

/// The driving stack's settings: the scenario's sections for the planner, the tracker and
/// the reference, and the planner's view of the road and the goal (derived by the scenario).
#[derive(Debug, Clone)]
pub struct DriveSettings {
    pub planner: PlannerSettings,
    pub mpc: MpcSettings,
    pub speed_profile: SpeedProfileSettings,
    pub following: FollowingSettings,
    pub map: PlanningMap,
    /// Where the planner aims.
    pub goal_region: GoalRegion,
    /// The goal pose's position: a planned path is continued straight to it, where the
    /// tracker stops.
    pub goal_position: Point,
}

impl DriveSettings {
    /// How the planner times its way past moving obstacles: with the speed profile the
    /// tracker follows.
    pub fn timing_model(&self, speed_max_mps: f64) -> TimingModel {
        TimingModel {
            acceleration_mps2: self.speed_profile.accel_mps2,
            cruise_speed_mps: reasonable_base::geom::kmh_to_mps(
                self.speed_profile.cruise_speed_kmh,
            )
            .min(speed_max_mps),
            max_lateral_accel_mps2: self.speed_profile.max_lateral_accel_mps2,
        }
    }
}

/// How one search of the planner went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttemptStatus {
    /// The search's own outcome.
    Search(PlanStatus),
    /// The planner refused the request (a start speed it cannot time, say).
    Refused,
}

/// One search of the planner from the ego's state now.
#[derive(Debug, Clone)]
pub struct PlanAttempt {
    pub status: AttemptStatus,
    /// Why the planner refused the request, when it did.
    pub detail: Option<String>,
    pub expanded: u64,
    pub cost: Option<CostBreakdown>,
    /// Wall time of the search, s (for the timings, never the records).
    pub plan_s: f64,
    /// The path found, not yet continued to the goal pose.
    pub path: Option<Path>,
}

/// What [`Driver::control`] did this step.
#[derive(Debug, Clone)]
pub struct Control {
    pub outcome: MpcOutcome,
    pub info: ReferenceInfo,
}

/// A response to adopt ([`Driver::adopt`]).
#[derive(Debug, Clone)]
pub struct Adoption {
    /// A new path (already continued to the goal), or `None` to keep the current one.
    pub path: Option<Path>,
    pub planned_around_agents: bool,
    pub weights: CostWeights,
    pub reference: ReferenceBuilder,
    /// The reference starts afresh (progress and stop latch forgotten).
    pub fresh_reference: bool,
}

/// Path points appended when a plan is extended to the goal pose, m apart.
const EXTENSION_SPACING_M: f64 = 0.25;

/// How often a held-up ego looks for a free lane, s.
const LANE_CHANGE_RETRY_S: f64 = 1.0;

/// A wait for an oncoming gap at least this long makes a timed path stale, s.
const PLAN_REFRESH_AFTER_WAIT_S: f64 = 0.5;

/// Below this speed the ego is standing, m/s.
const WAITING_SPEED_MPS: f64 = 0.3;

/// The ego's driving stack.
#[derive(Debug)]
pub struct Driver {
    settings: DriveSettings,
    timing: TimingModel,
    planner: Planner,
    mpc: Mpc,
    reference: ReferenceBuilder,
    reference_points: Vec<ReferencePoint>,
    path: Path,
    /// 0 for the initial plan, one more for each path adopted since.
    path_index: u32,
    /// The current path was planned with the agents' predicted occupancy as obstacles.
    planned_around_agents: bool,
    weights: CostWeights,
    /// When the ego last looked for a free lane, s.
    last_lane_change_try_s: Option<f64>,
    /// Since when the ego has been standing for a predicted conflict on a path planned around
    /// the agents, s.
    waiting_since_s: Option<f64>,
    lane_changes: u64,
    plan_refreshes: u64,
    mpc_fallbacks: u64,
}

impl Driver {
    /// Sets up the planner and the tracker for `world`'s ego, and plans the initial path (with
    /// the initial weights: the oncoming lane forbidden, moving agents not obstacles, standing
    /// ones are). If that plan fails, the ego follows a straight path to the goal (the safe
    /// fallback).
    pub fn new(settings: DriveSettings, world: &World) -> Result<Self, Vec<SettingError>> {
        let model = &world.model;
        let mut planner = Planner::new(settings.planner.clone(), model.geometry())?;
        let mpc = Mpc::new(&settings.mpc, model, world.dt_s)?;
        let reference = ReferenceBuilder::new(
            settings.speed_profile.clone(),
            settings.following.clone(),
            model.limits().speed_max_mps(),
        )?;
        let timing = settings.timing_model(model.limits().speed_max_mps());
        let weights = settings.planner.weights;
        let standing = standing_obstacles(world);
        let request = PlanRequest {
            start: world.ego.pose(),
            start_speed_mps: world.ego.speed_mps,
            goal: settings.goal_region,
            map: &settings.map,
            obstacles: &standing,
            weights,
            timing,
        };
        let path = match planner.plan(&request) {
            Ok(PlanOutcome {
                status: PlanStatus::Found,
                path: Some(path),
                ..
            }) => path.extended_to(settings.goal_position, EXTENSION_SPACING_M),
            _ => straight_to_goal(settings.goal_position, world),
        };
        let horizon = settings.mpc.horizon_steps;
        Ok(Self {
            settings,
            timing,
            planner,
            mpc,
            reference,
            reference_points: vec![
                ReferencePoint {
                    x_m: 0.0,
                    y_m: 0.0,
                    heading_rad: 0.0,
                    speed_mps: 0.0
                };
                horizon
            ],
            path,
            path_index: 0,
            planned_around_agents: false,
            weights,
            last_lane_change_try_s: None,
            waiting_since_s: None,
            lane_changes: 0,
            plan_refreshes: 0,
            mpc_fallbacks: 0,
        })
    }

    pub fn settings(&self) -> &DriveSettings {
        &self.settings
    }

    /// The planner's settings (its weights, the replan weights, the passing clearance).
    pub fn planner_settings(&self) -> &PlannerSettings {
        self.planner.settings()
    }

    /// The path being followed now.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn path_index(&self) -> u32 {
        self.path_index
    }

    pub fn planned_around_agents(&self) -> bool {
        self.planned_around_agents
    }

    /// The planner's weights now (w4 is lowered by a replan).
    pub fn weights(&self) -> CostWeights {
        self.weights
    }

    /// The reference builder as it stands (progress, stop latch, a hold under way).
    pub fn reference(&self) -> &ReferenceBuilder {
        &self.reference
    }

    /// The last reference points given to the tracker.
    pub fn reference_points(&self) -> &[ReferencePoint] {
        &self.reference_points
    }

    /// The tracker (a rollout's own MPC continues from it).
    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    pub fn lane_changes(&self) -> u64 {
        self.lane_changes
    }

    pub fn plan_refreshes(&self) -> u64 {
        self.plan_refreshes
    }

    pub fn mpc_fallbacks(&self) -> u64 {
        self.mpc_fallbacks
    }

    /// One control step at `t_s` from the world as the ego perceives it: the reference along
    /// the path, a lane change if held up, a fresh plan after a wait, and the MPC's input.
    pub fn control(&mut self, world: &World, t_s: f64) -> Control {
        let views = AgentView::all_in(world, self.planned_around_agents);
        let info = self.reference.build(
            &self.path,
            &world.ego,
            &world.model,
            &views,
            &OncomingLanes(world.road.oncoming_lanes()),
            world.dt_s,
            &mut self.reference_points,
        );
        drop(views);
        self.change_lane_if_held_up(world, &info, t_s);
        self.refresh_plan_after_waiting(world, &info, t_s);
        let outcome = self
            .mpc
            .step(&world.ego, world.applied, &self.reference_points);
        if outcome.fallback_used {
            self.mpc_fallbacks += 1;
        }
        Control { outcome, info }
    }

    /// Held up behind an agent going the same way on a road with more than one lane in the
    /// ego's direction: looks for a legal path (today's weights, so the oncoming lanes stay as
    /// they are) around every agent's predicted motion, and takes it if there is one: the
    /// lane change any driver would make. Tried at most once a second.
    fn change_lane_if_held_up(&mut self, world: &World, info: &ReferenceInfo, t_s: f64) {
        let held_up_by = info
            .conflict_with
            .filter(|_| !info.waiting_for_gap)
            .filter(|&i| world.agent_states[i].travel_on(&world.road) == Travel::WithTraffic);
        if held_up_by.is_none()
            || world.road.settings.lanes_each_way < 2
            || self
                .last_lane_change_try_s
                .is_some_and(|last| t_s - last < LANE_CHANGE_RETRY_S)
        {
            return;
        }
        self.last_lane_change_try_s = Some(t_s);
        if let Some(path) = self.plan_around_agents(world) {
            self.path = path;
            self.path_index += 1;
            self.planned_around_agents = true;
            self.reference.reset();
            // The previous solution tracked the old path: no point to linearise about.
            self.mpc.reset();
            self.lane_changes += 1;
        }
    }

    /// A path planned around the agents' predicted motion is timed: after the ego stood
    /// waiting (for a gap in oncoming traffic, an agent in the way), the agents are not where
    /// the plan expected them (a pass planned before the wait would end beside the cyclist,
    /// not ahead of it). When the wait ends, the path is planned again from here, with
    /// today's weights; if no path is found the old one is kept.
    fn refresh_plan_after_waiting(&mut self, world: &World, info: &ReferenceInfo, t_s: f64) {
        // Stopped for a predicted conflict (an oncoming gap too small, an agent in the way)
        // on a timed path: waiting.
        let stopped = world.ego.speed_mps.abs() < WAITING_SPEED_MPS;
        if info.conflict_predicted && stopped && self.planned_around_agents {
            self.waiting_since_s.get_or_insert(t_s);
            return;
        }
        let Some(since) = self.waiting_since_s.take() else {
            return;
        };
        if t_s - since < PLAN_REFRESH_AFTER_WAIT_S {
            return;
        }
        if let Some(path) = self.plan_around_agents(world) {
            self.path = path;
            self.path_index += 1;
            self.reference.reset();
            // The previous solution tracked the old path.
            self.mpc.reset();
            self.plan_refreshes += 1;
        }
    }

    /// A path from here to the goal around every agent's predicted motion, with today's
    /// weights (the oncoming lanes as they are now); `None` if the search finds none.
    fn plan_around_agents(&mut self, world: &World) -> Option<Path> {
        let obstacles = predicted_obstacles(world);
        self.plan_from_here(world, self.weights, &obstacles)
            .path
            .map(|p| self.extended_to_goal(p))
    }

    /// A search from the ego's state now to the goal with `weights` around `obstacles`; the
    /// path is not extended to the goal pose yet ([`Self::extended_to_goal`]).
    pub fn plan_from_here(
        &mut self,
        world: &World,
        weights: CostWeights,
        obstacles: &[Obstacle],
    ) -> PlanAttempt {
        let request = PlanRequest {
            start: world.ego.pose(),
            start_speed_mps: world.ego.speed_mps.max(0.0),
            goal: self.settings.goal_region,
            map: &self.settings.map,
            obstacles,
            weights,
            timing: self.timing,
        };
        match self.planner.plan(&request) {
            Ok(outcome) => PlanAttempt {
                status: AttemptStatus::Search(outcome.status),
                detail: None,
                expanded: outcome.stats.expanded as u64,
                cost: outcome.cost,
                plan_s: outcome.stats.elapsed_s,
                path: outcome.path.filter(|_| outcome.status == PlanStatus::Found),
            },
            // A request the planner refuses (e.g. a start speed it cannot time): reported
            // with the planner's reason; the caller keeps the old path.
            Err(e) => PlanAttempt {
                status: AttemptStatus::Refused,
                detail: Some(e.to_string()),
                expanded: 0,
                cost: None,
                plan_s: 0.0,
                path: None,
            },
        }
    }

    /// A planned path ends at its first sample inside the goal region; the tracker should
    /// stop at the goal pose, so the path is continued straight to it
    /// ([`Path::extended_to`]).
    pub fn extended_to_goal(&self, path: Path) -> Path {
        path.extended_to(self.settings.goal_position, EXTENSION_SPACING_M)
    }

    /// Follows `path` (already continued to the goal) from the next step: the paper's
    /// replan, planned with `weights`, around the agents or not. The reference and the
    /// tracker start afresh: the previous solution tracked the old path (there a stop behind
    /// the cyclist, where the linear model cannot see the steering), and over a long horizon
    /// its linearisation misleads the QP by metres.
    pub fn follow(&mut self, path: Path, planned_around_agents: bool, weights: CostWeights) {
        self.path = path;
        self.path_index += 1;
        self.planned_around_agents = planned_around_agents;
        self.weights = weights;
        self.reference.reset();
        self.mpc.reset();
    }

    /// Adopts a judged decision's response: a new path (the tracker starts afresh), or the
    /// current one with another reference (a new speed profile, a longer following gap, a
    /// hold).
    pub fn adopt(&mut self, response: Adoption) {
        if let Some(path) = response.path {
            self.path = path;
            self.path_index += 1;
            self.mpc.reset();
        }
        self.planned_around_agents = response.planned_around_agents;
        self.weights = response.weights;
        self.reference = response.reference;
        if response.fresh_reference {
            self.reference.reset();
        }
    }
}

/// The agents standing still (a parked car, road works; a cyclist at rest), as obstacles
/// for every plan.
pub fn standing_obstacles(world: &World) -> Vec<Obstacle> {
    (0..world.agents.len())
        .filter(|&i| matches!(world.agents[i].motion, Motion::ConstantVelocity(s) if s.speed_mps == 0.0))
        .map(|i| Obstacle::Static(bounding_box(&world.agent_corners(i))))
        .collect()
}

/// Every agent's predicted occupancy from now over its prediction horizon, as the planner's
/// boxes (a route as its straight pieces), times relative to now.
pub fn predicted_obstacles(world: &World) -> Vec<Obstacle> {
    let now_s = world.time_s();
    let mut out = Vec::new();
    for (i, agent) in world.agents.iter().enumerate() {
        let horizon_s = agent.prediction_horizon_s;
        match &agent.motion {
            Motion::ConstantVelocity(_) | Motion::Perturbed(_) => out.push(Obstacle::Moving {
                box_at_t0: bounding_box(&world.agent_corners(i)),
                velocity_mps: world.agent_states[i].velocity_mps(),
                from_s: 0.0,
                horizon_s,
            }),
            Motion::Route(_) => {
                for (start_s, end_s, state) in agent.motion.pieces(now_s) {
                    let (from_s, to_s) = (start_s - now_s, (end_s - now_s).min(horizon_s));
                    if from_s > horizon_s {
                        break;
                    }
                    let v = state.velocity_mps();
                    let b = bounding_box(&agent.corners(&state));
                    // The box the piece would have at the request's start, so that it is at `b`
                    // at `from_s`.
                    out.push(Obstacle::Moving {
                        box_at_t0: Aabb {
                            min_x_m: b.min_x_m - v.x * from_s,
                            max_x_m: b.max_x_m - v.x * from_s,
                            min_y_m: b.min_y_m - v.y * from_s,
                            max_y_m: b.max_y_m - v.y * from_s,
                        },
                        velocity_mps: v,
                        from_s,
                        horizon_s: to_s,
                    });
                }
            }
        }
    }
    out
}

fn bounding_box(corners: &[Point]) -> Aabb {
    let mut b = Aabb {
        min_x_m: f64::INFINITY,
        max_x_m: f64::NEG_INFINITY,
        min_y_m: f64::INFINITY,
        max_y_m: f64::NEG_INFINITY,
    };
    for c in corners {
        b.min_x_m = b.min_x_m.min(c.x);
        b.max_x_m = b.max_x_m.max(c.x);
        b.min_y_m = b.min_y_m.min(c.y);
        b.max_y_m = b.max_y_m.max(c.y);
    }
    b
}

/// The path sampled about every metre, `[x_m, y_m]` (for explanations).
pub fn sample_path(path: &Path) -> Vec<[f64; 2]> {
    let n = path.length_m().ceil().max(1.0) as usize;
    (0..=n)
        .map(|i| {
            let p = path.sample_at(path.length_m() * i as f64 / n as f64);
            [p.x_m, p.y_m]
        })
        .collect()
}

/// The fallback when the initial plan fails: straight from the start to the goal (or, if
/// they coincide, straight ahead along the road).
fn straight_to_goal(goal: Point, world: &World) -> Path {
    let start = world.ego.pose().position();
    let along_road = world
        .road
        .centre_line()
        .tangent_at(world.road.along_m(start));
    Path::straight(start, goal, EXTENSION_SPACING_M)
        .or_else(|_| Path::straight(start, start + along_road, EXTENSION_SPACING_M))
        .unwrap_or_else(|_| Path::stationary(start))
}
