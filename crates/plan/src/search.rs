//! A* over the lattice the motion primitives span (hybrid-A* style: nodes keep their exact
//! continuous pose; the closed set is over (x, y, heading) cells).
//!
//! # Cost (the paper's eq. 7), accrued along the path
//! `J = w1 J_length + w2 J_smoothness + w3 J_clearance + w4 J_traffic_rule`, with Δs the
//! sample spacing and sums over every path sample after the start:
//! - `J_length` = path length, metres;
//! - `J_smoothness` = Σ |heading change| of the primitives, radians (`|κ| ℓ` per primitive);
//! - `J_clearance` = Σ Δs / max(clearance, floor), where clearance is the gap between the
//!   collision circles and the nearest obstacle (static or moving; the map's edges and
//!   pavements are hard constraints, not part of it); 0 where no obstacle is known;
//! - `J_traffic_rule` = Σ Δs · intrusion depth of the body box into the traffic-rule regions
//!   (square metres; see [`VehicleGeometry::intrusion_depth_m`]). With w4 = inf a sample with
//!   any intrusion (more than 1 nm) is forbidden instead.
//!
//! # Heuristic (admissible and consistent)
//! `h = w1 · dist(p, goal area) + w2 · max(0, |ψ − ψ_goal| − tolerance)`. Every path from a
//! node ends at a sample inside the goal area, so its length is at least the straight-line
//! distance from the node's position to that area; and its total |heading change| is at least
//! the wrapped angle from the node's heading to the goal's tolerance band. The other terms
//! are >= 0, so h never exceeds the true cost to go. Both parts change along an edge by at
//! most what the edge costs in that term (distance to a set is 1-Lipschitz, and the heading
//! part by at most the edge's |Δψ|), so h is also consistent: the first expansion of a cell
//! is by its cheapest node (up to the closed set's discretisation).
//!
//! # Moving obstacles
//! A sample at arc length s is reached at `t = timing.time_at(start_speed, s)` and checked
//! against each moving obstacle's predicted box over `[t - m, t + m]`,
//! `m = min(time_margin_s, time_margin_per_s · t)` (see [`PlannerSettings`]); beyond an
//! obstacle's prediction horizon it is not checked (see [`Obstacle::Moving`]).
//!
//! # Determinism
//! The open set orders by f, then smaller h (deeper first), then creation order; children
//! are generated in the settings' primitive order. No hash map is used at all.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::TAU;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use reasonable_base::geom::{Point, Pose, angle_diff, wrap_angle};
use reasonable_base::settings::{SettingError, Validator};

use super::map::{
    GoalRegion, MAX_COORDINATE_M, Obstacle, PlanningMap, PoseCheck, check_pose, check_pose_with,
    validate_obstacles,
};
use super::path::{Path, PathPoint, PathSegment};
use super::primitives::{LocalSample, Primitive};
use super::settings::{CostWeights, PlannerSettings, TimingModel};
use reasonable_base::body::{VehicleGeometry, overlap_area_m2};

/// Intrusion below this depth (metres) is contact, not intrusion (rounding at a lane edge).
const INTRUSION_TOLERANCE_M: f64 = 1e-9;
/// Largest closed-set grid the planner allocates (x cells · y cells · heading bins).
pub const MAX_GRID_CELLS: usize = 20_000_000;

/// One search: where from, where to, in what world, at what weights.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// The rear axle's pose at the start.
    pub start: Pose,
    /// The ego's speed at the start, m/s, for the timing model.
    pub start_speed_mps: f64,
    pub goal: GoalRegion,
    pub map: &'a PlanningMap,
    pub obstacles: &'a [Obstacle],
    pub weights: CostWeights,
    /// Estimates when each path sample is reached, for moving obstacles.
    pub timing: TimingModel,
}

/// How a search ended. Outcomes, not errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// A path to the goal region; it is the cheapest on the lattice up to the closed set's
    /// resolution.
    Found,
    /// The open set emptied: no collision-free path on the lattice.
    NoPath,
    /// `max_expansions` nodes were expanded without reaching the goal.
    BudgetExhausted,
    /// The start pose itself collides or lies outside the search bounds
    /// ([`Planner::check_pose`] tells why).
    StartBlocked,
}

/// The cost of a path, term by term, and the weighted total `J` of eq. 7.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CostBreakdown {
    /// `J_length`, metres: the path's length, a bend counting at the time it takes when the
    /// tracker slows for it (`TimingModel::bend_factor`; plain length without a limit).
    pub length_m: f64,
    /// `J_smoothness`, total |heading change|, radians.
    pub smoothness_rad: f64,
    /// `J_clearance` = ∫ ds / max(clearance, floor), dimensionless.
    pub clearance: f64,
    /// `J_traffic_rule` = ∫ intrusion depth ds, square metres.
    pub traffic_rule_m2: f64,
    /// `w1 J_length + w2 J_smoothness + w3 J_clearance + w4 J_traffic_rule` (a term with
    /// J = 0 adds 0 even when its weight is inf).
    pub total: f64,
}

/// Search statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanStats {
    /// Nodes taken from the open set and expanded.
    pub expanded: usize,
    /// Collision-free children added to the open set (goal-reaching ones included).
    pub generated: usize,
    /// Wall-clock time of the search, seconds. The only non-deterministic number here: keep
    /// it out of golden outputs.
    pub elapsed_s: f64,
}

/// A search's result: status, and for `Found` the path and its cost.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutcome {
    pub status: PlanStatus,
    pub path: Option<Path>,
    pub cost: Option<CostBreakdown>,
    pub stats: PlanStats,
}

/// A plan request that cannot be searched (bad numbers, not a failed search).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("invalid plan request: {}", join_errors(.0))]
    InvalidRequest(Vec<SettingError>),
}

fn join_errors(errors: &[SettingError]) -> String {
    errors
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The admissible heuristic of the module docs: a lower bound on the cost from `pose` to the
/// goal region.
pub fn heuristic(pose: &Pose, goal: &GoalRegion, weights: &CostWeights) -> f64 {
    let distance_m = goal.area.distance_to(pose.position());
    let turn_rad = (angle_diff(pose.heading_rad, goal.heading_rad).abs()
        - goal.heading_tolerance_rad)
        .max(0.0);
    weights.length * distance_m + weighted(weights.smoothness, turn_rad)
}

/// `w · j`, with 0 for j = 0 even when w is inf.
fn weighted(w: f64, j: f64) -> f64 {
    if j == 0.0 { 0.0 } else { w * j }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    x_m: f64,
    y_m: f64,
    heading_rad: f64,
    cos: f64,
    sin: f64,
    /// Arc length from the start, metres.
    s_m: f64,
    g: f64,
    j: Terms,
    parent: u32,
    primitive: u16,
    /// Index of the primitive's last sample on the path (< the last for a goal edge).
    end_sample: u16,
    goal: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Terms {
    length_m: f64,
    smoothness_rad: f64,
    clearance: f64,
    traffic_rule_m2: f64,
}

impl Terms {
    fn plus(self, o: Terms) -> Terms {
        Terms {
            length_m: self.length_m + o.length_m,
            smoothness_rad: self.smoothness_rad + o.smoothness_rad,
            clearance: self.clearance + o.clearance,
            traffic_rule_m2: self.traffic_rule_m2 + o.traffic_rule_m2,
        }
    }

    fn cost(&self, w: &CostWeights) -> f64 {
        weighted(w.length, self.length_m)
            + weighted(w.smoothness, self.smoothness_rad)
            + weighted(w.clearance, self.clearance)
            + weighted(w.traffic_rule, self.traffic_rule_m2)
    }
}

#[derive(Debug, Clone, Copy)]
struct OpenEntry {
    f: f64,
    h: f64,
    node: u32,
}

impl PartialEq for OpenEntry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for OpenEntry {}
impl PartialOrd for OpenEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for OpenEntry {
    /// `BinaryHeap` pops the greatest: the greatest here is the smallest f, then h, then id.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then(other.h.total_cmp(&self.h))
            .then(other.node.cmp(&self.node))
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// The search that last touched this cell; older stamps mean "untouched".
    stamp: u32,
    closed: bool,
    best_g: f64,
}

/// The closed-set grid over the map's drivable width and search length.
#[derive(Debug, Clone, Copy)]
struct Grid {
    min_x_m: f64,
    min_y_m: f64,
    inv_res: f64,
    nx: usize,
    ny: usize,
    bins: usize,
}

impl Grid {
    fn index(&self, x_m: f64, y_m: f64, heading_rad: f64) -> usize {
        let ix = (((x_m - self.min_x_m) * self.inv_res).floor().max(0.0) as usize).min(self.nx - 1);
        let iy = (((y_m - self.min_y_m) * self.inv_res).floor().max(0.0) as usize).min(self.ny - 1);
        let turn = heading_rad.rem_euclid(TAU) / TAU;
        let ih = ((turn * self.bins as f64).floor() as usize) % self.bins;
        (iy * self.nx + ix) * self.bins + ih
    }
}

/// A collision-free edge: where it ends and what it costs.
#[derive(Debug, Clone, Copy)]
struct Edge {
    end_sample: usize,
    terms: Terms,
    goal: bool,
}

/// The A* planner. Holds the primitives and reusable search buffers, so repeated plans do not
/// allocate once the buffers have grown (hence `plan(&mut self)`; clone it for another
/// thread).
#[derive(Debug, Clone)]
pub struct Planner {
    settings: PlannerSettings,
    geometry: VehicleGeometry,
    primitives: Vec<Primitive>,
    nodes: Vec<Node>,
    open: BinaryHeap<OpenEntry>,
    cells: Vec<Cell>,
    stamp: u32,
    chain: Vec<u32>,
}

impl Planner {
    /// Validates the settings and the vehicle's geometry (errors keyed `shape.*` for the
    /// latter) and generates the primitives. The geometry is the simulated vehicle's own
    /// (`BicycleModel::geometry`), so the planner plans with the body that is driven.
    pub fn new(
        settings: PlannerSettings,
        geometry: &VehicleGeometry,
    ) -> Result<Self, Vec<SettingError>> {
        let mut v = Validator::new();
        v.extend_prefixed("", settings.validate().err().unwrap_or_default());
        v.extend_prefixed("shape", geometry.validate().err().unwrap_or_default());
        v.finish()?;
        let primitives = settings
            .steering_angles_rad
            .iter()
            .map(|&delta| {
                Primitive::new(
                    delta,
                    geometry.wheelbase_m,
                    settings.primitive_length_m,
                    settings.sample_spacing_m,
                )
            })
            .collect();
        Ok(Self {
            settings,
            geometry: geometry.clone(),
            primitives,
            nodes: Vec::new(),
            open: BinaryHeap::new(),
            cells: Vec::new(),
            stamp: 0,
            chain: Vec::new(),
        })
    }

    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    pub fn geometry(&self) -> &VehicleGeometry {
        &self.geometry
    }

    /// The motion primitives, in the settings' steering order.
    pub fn primitives(&self) -> &[Primitive] {
        &self.primitives
    }

    /// The planner's collision check of one pose at time `time_s` (seconds from the request's
    /// start), with the settings' time margin at that time.
    pub fn check_pose(
        &self,
        map: &PlanningMap,
        obstacles: &[Obstacle],
        pose: &Pose,
        time_s: f64,
    ) -> PoseCheck {
        check_pose(
            &self.geometry,
            map,
            obstacles,
            pose,
            time_s,
            self.settings.time_margin_at(time_s),
        )
    }

    /// The cost terms and total of a path's samples as the planner accrues them (each point
    /// after the first contributes its spacing; smoothness from the heading changes), with
    /// `start_speed_mps` and `timing` placing moving obstacles. `None` if a sample collides
    /// or, with w4 = inf, intrudes into a traffic-rule region.
    pub fn evaluate_path(&self, path: &Path, req: &PlanRequest) -> Option<CostBreakdown> {
        let mut terms = Terms::default();
        let points = path.points();
        for pair in points.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let ds = b.s_m - a.s_m;
            let sample = self.sample_terms(req, b.x_m, b.y_m, b.heading_rad, b.s_m, ds)?;
            terms = terms.plus(Terms {
                length_m: ds * req.timing.bend_factor(a.curvature_per_m),
                smoothness_rad: angle_diff(b.heading_rad, a.heading_rad).abs(),
                ..sample
            });
        }
        Some(breakdown(&terms, &req.weights))
    }

    /// Clearance and traffic-rule terms of one sample, `None` when it is not allowed.
    fn sample_terms(
        &self,
        req: &PlanRequest,
        x_m: f64,
        y_m: f64,
        heading_rad: f64,
        s_m: f64,
        ds_m: f64,
    ) -> Option<Terms> {
        let (sin, cos) = heading_rad.sin_cos();
        self.sample_terms_with(req, x_m, y_m, cos, sin, s_m, ds_m)
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn sample_terms_with(
        &self,
        req: &PlanRequest,
        x_m: f64,
        y_m: f64,
        cos: f64,
        sin: f64,
        s_m: f64,
        ds_m: f64,
    ) -> Option<Terms> {
        let time_s = if req.obstacles.is_empty() {
            0.0
        } else {
            req.timing.time_at(req.start_speed_mps, s_m)
        };
        let clearance_m = match check_pose_with(
            &self.geometry,
            req.map,
            req.obstacles,
            x_m,
            y_m,
            cos,
            sin,
            time_s,
            self.settings.time_margin_at(time_s),
        ) {
            PoseCheck::Free { clearance_m } => clearance_m,
            _ => return None,
        };
        let clearance = if clearance_m.is_finite() {
            ds_m / clearance_m.max(self.settings.clearance_floor_m)
        } else {
            0.0
        };
        let mut traffic_rule_m2 = 0.0;
        if !req.map.traffic_rule_regions.is_empty() {
            let corners = self.geometry.body_corners_with(x_m, y_m, cos, sin);
            for region in &req.map.traffic_rule_regions {
                let depth_m = overlap_area_m2(&corners, region) / self.geometry.length_m;
                if depth_m > INTRUSION_TOLERANCE_M {
                    if req.weights.traffic_rule_forbidden() {
                        return None;
                    }
                    traffic_rule_m2 += ds_m * depth_m;
                }
            }
        }
        Some(Terms {
            length_m: 0.0,
            smoothness_rad: 0.0,
            clearance,
            traffic_rule_m2,
        })
    }

    /// Searches for the cheapest path from `req.start` to `req.goal`. `Err` only for a
    /// request with bad numbers; every search result is an `Ok` outcome.
    pub fn plan(&mut self, req: &PlanRequest) -> Result<PlanOutcome, PlanError> {
        let started = Instant::now();
        self.validate_request(req)?;
        let widened: Vec<Obstacle>;
        let widened_req;
        let req = if self.settings.passing_clearance_m > 0.0 {
            widened = req
                .obstacles
                .iter()
                .map(|o| o.widened(self.settings.passing_clearance_m))
                .collect();
            widened_req = PlanRequest {
                obstacles: &widened,
                ..*req
            };
            &widened_req
        } else {
            req
        };
        let grid = self.grid_for(req.map)?;
        let mut stats = PlanStats::default();
        let done = |status, path, cost, mut stats: PlanStats| {
            stats.elapsed_s = started.elapsed().as_secs_f64();
            Ok(PlanOutcome {
                status,
                path,
                cost,
                stats,
            })
        };

        let start = Pose::new(
            req.start.x_m,
            req.start.y_m,
            wrap_angle(req.start.heading_rad),
        );
        if !self
            .check_pose(req.map, req.obstacles, &start, 0.0)
            .is_free()
        {
            return done(PlanStatus::StartBlocked, None, None, stats);
        }
        let (sin, cos) = start.heading_rad.sin_cos();
        self.reset_buffers(grid);
        self.nodes.push(Node {
            x_m: start.x_m,
            y_m: start.y_m,
            heading_rad: start.heading_rad,
            cos,
            sin,
            s_m: 0.0,
            g: 0.0,
            j: Terms::default(),
            parent: u32::MAX,
            primitive: 0,
            end_sample: 0,
            goal: req.goal.contains(&start),
        });
        self.open.push(OpenEntry {
            f: heuristic(&start, &req.goal, &req.weights),
            h: 0.0,
            node: 0,
        });

        while let Some(entry) = self.open.pop() {
            let node = self.nodes[entry.node as usize];
            if node.goal {
                let path = self.build_path(entry.node);
                let cost = breakdown(&node.j, &req.weights);
                return done(PlanStatus::Found, Some(path), Some(cost), stats);
            }
            let cell = current_cell(
                &mut self.cells,
                self.stamp,
                grid.index(node.x_m, node.y_m, node.heading_rad),
            );
            if cell.closed {
                continue;
            }
            if stats.expanded >= self.settings.max_expansions {
                return done(PlanStatus::BudgetExhausted, None, None, stats);
            }
            cell.closed = true;
            stats.expanded += 1;

            for (p, prim) in self.primitives.iter().enumerate() {
                let Some(edge) = self.evaluate_edge(req, &node, prim) else {
                    continue;
                };
                let end = prim.samples[edge.end_sample];
                let x_m = node.x_m + node.cos * end.forward_m - node.sin * end.left_m;
                let y_m = node.y_m + node.sin * end.forward_m + node.cos * end.left_m;
                let heading_rad = wrap_angle(node.heading_rad + end.heading_change_rad);
                let j = node.j.plus(edge.terms);
                let g = node.g + edge.terms.cost(&req.weights);
                let child_pose = Pose::new(x_m, y_m, heading_rad);
                let h = if edge.goal {
                    0.0
                } else {
                    let c = current_cell(
                        &mut self.cells,
                        self.stamp,
                        grid.index(x_m, y_m, heading_rad),
                    );
                    if c.closed || g >= c.best_g {
                        continue;
                    }
                    c.best_g = g;
                    heuristic(&child_pose, &req.goal, &req.weights)
                };
                let (sin, cos) = heading_rad.sin_cos();
                let id = self.nodes.len() as u32;
                self.nodes.push(Node {
                    x_m,
                    y_m,
                    heading_rad,
                    cos,
                    sin,
                    s_m: node.s_m + end.s_m,
                    g,
                    j,
                    parent: entry.node,
                    primitive: p as u16,
                    end_sample: edge.end_sample as u16,
                    goal: edge.goal,
                });
                self.open.push(OpenEntry {
                    f: g + h,
                    h,
                    node: id,
                });
                stats.generated += 1;
            }
        }
        done(PlanStatus::NoPath, None, None, stats)
    }

    /// Walks a primitive from `node`, checking every sample after the first; stops at the
    /// first sample inside the goal region.
    fn evaluate_edge(&self, req: &PlanRequest, node: &Node, prim: &Primitive) -> Option<Edge> {
        let ds_m = prim.spacing_m();
        let mut terms = Terms::default();
        let goal = &req.goal;
        // Length as time at the cruise speed: a bend the tracker slows for counts longer (at
        // least its length, so the heuristic stays a lower bound). Moving obstacles are still
        // timed at the plain arc length: timed by the bends, the search learnt to weave in its
        // lane to arrive later and stay behind a 20 km/h cyclist instead of passing it.
        let bend = req.timing.bend_factor(prim.curvature_per_m);
        for (j, ls) in prim.samples.iter().enumerate().skip(1) {
            let (x_m, y_m) = to_world(node, ls);
            let cos = node.cos * ls.cos - node.sin * ls.sin;
            let sin = node.sin * ls.cos + node.cos * ls.sin;
            let sample =
                self.sample_terms_with(req, x_m, y_m, cos, sin, node.s_m + ls.s_m, ds_m)?;
            terms.clearance += sample.clearance;
            terms.traffic_rule_m2 += sample.traffic_rule_m2;
            if goal.area.contains(Point::new(x_m, y_m))
                && angle_diff(node.heading_rad + ls.heading_change_rad, goal.heading_rad).abs()
                    <= goal.heading_tolerance_rad
            {
                terms.length_m = ls.s_m * bend;
                terms.smoothness_rad = ls.heading_change_rad.abs();
                return Some(Edge {
                    end_sample: j,
                    terms,
                    goal: true,
                });
            }
        }
        let last = prim.samples.len() - 1;
        terms.length_m = prim.samples[last].s_m * bend;
        terms.smoothness_rad = prim.samples[last].heading_change_rad.abs();
        Some(Edge {
            end_sample: last,
            terms,
            goal: false,
        })
    }

    fn validate_request(&self, req: &PlanRequest) -> Result<(), PlanError> {
        let mut v = Validator::new();
        let c = MAX_COORDINATE_M;
        v.check_range("start.x_m", req.start.x_m, -c, c);
        v.check_range("start.y_m", req.start.y_m, -c, c);
        v.check_range("start.heading_rad", req.start.heading_rad, -1e3, 1e3);
        v.check_range("start_speed_mps", req.start_speed_mps, -1e3, 1e3);
        req.goal.validate("goal", &mut v);
        v.extend_prefixed("map", req.map.validate().err().unwrap_or_default());
        validate_obstacles(req.obstacles, &mut v);
        v.extend_prefixed("weights", req.weights.validate().err().unwrap_or_default());
        v.extend_prefixed("timing", req.timing.validate().err().unwrap_or_default());
        if req.start_speed_mps <= 0.0
            && req.timing.acceleration_mps2 == 0.0
            && req
                .obstacles
                .iter()
                .any(|o| matches!(o, Obstacle::Moving { .. }))
        {
            v.push(
                SettingError::new(
                    "start_speed_mps",
                    "with no start speed and no acceleration the timing model never moves, \
                     so moving obstacles cannot be placed",
                )
                .with_allowed("start_speed_mps > 0 or timing.acceleration_mps2 > 0"),
            );
        }
        v.finish().map_err(PlanError::InvalidRequest)
    }

    fn grid_for(&self, map: &PlanningMap) -> Result<Grid, PlanError> {
        let res = self.settings.grid_resolution_m;
        let nx = ((map.drivable_max_x_m - map.drivable_min_x_m) / res).ceil() + 1.0;
        let ny = ((map.search_max_y_m - map.search_min_y_m) / res).ceil() + 1.0;
        let bins = self.settings.heading_bins;
        let cells = nx * ny * bins as f64;
        let allowed = MAX_GRID_CELLS as f64;
        if !matches!(
            cells.partial_cmp(&allowed),
            Some(Ordering::Less | Ordering::Equal)
        ) {
            return Err(PlanError::InvalidRequest(vec![
                SettingError::new(
                    "map",
                    format!(
                        "the search area needs {cells:.0} closed-set cells at \
                         grid_resolution_m = {res} and {bins} heading bins"
                    ),
                )
                .with_allowed(format!("at most {MAX_GRID_CELLS} cells")),
            ]));
        }
        Ok(Grid {
            min_x_m: map.drivable_min_x_m,
            min_y_m: map.search_min_y_m,
            inv_res: 1.0 / res,
            nx: nx as usize,
            ny: ny as usize,
            bins,
        })
    }

    fn reset_buffers(&mut self, grid: Grid) {
        self.nodes.clear();
        self.open.clear();
        let n = grid.nx * grid.ny * grid.bins;
        if self.cells.len() < n {
            self.cells.resize(n, Cell::default());
        }
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            // Stamps wrapped: clear so that no stale cell looks current.
            self.cells.fill(Cell::default());
            self.stamp = 1;
        }
    }

    fn build_path(&mut self, goal_node: u32) -> Path {
        self.chain.clear();
        let mut id = goal_node;
        while id != u32::MAX {
            self.chain.push(id);
            id = self.nodes[id as usize].parent;
        }
        self.chain.reverse();
        let root = self.nodes[self.chain[0] as usize];
        let first_curvature = self.chain.get(1).map_or(0.0, |&c| {
            self.primitives[self.nodes[c as usize].primitive as usize].curvature_per_m
        });
        let mut points = vec![PathPoint {
            x_m: root.x_m,
            y_m: root.y_m,
            heading_rad: root.heading_rad,
            s_m: 0.0,
            curvature_per_m: first_curvature,
        }];
        let mut segments = Vec::with_capacity(self.chain.len().saturating_sub(1));
        for &id in &self.chain[1..] {
            let node = self.nodes[id as usize];
            let parent = self.nodes[node.parent as usize];
            let prim = &self.primitives[node.primitive as usize];
            if let Some(last) = points.last_mut() {
                last.curvature_per_m = prim.curvature_per_m;
            }
            let end = node.end_sample as usize;
            segments.push(PathSegment {
                steering_rad: prim.steering_rad,
                curvature_per_m: prim.curvature_per_m,
                start_s_m: parent.s_m,
                length_m: prim.samples[end].s_m,
            });
            for ls in &prim.samples[1..=end] {
                let (x_m, y_m) = to_world(&parent, ls);
                points.push(PathPoint {
                    x_m,
                    y_m,
                    heading_rad: wrap_angle(parent.heading_rad + ls.heading_change_rad),
                    s_m: parent.s_m + ls.s_m,
                    curvature_per_m: prim.curvature_per_m,
                });
            }
        }
        Path::from_parts(points, segments)
    }
}

/// The cell at `index` as seen by the search with `stamp`: reset if an older search left it.
fn current_cell(cells: &mut [Cell], stamp: u32, index: usize) -> &mut Cell {
    let c = &mut cells[index];
    if c.stamp != stamp {
        *c = Cell {
            stamp,
            closed: false,
            best_g: f64::INFINITY,
        };
    }
    c
}

fn to_world(node: &Node, ls: &LocalSample) -> (f64, f64) {
    (
        node.x_m + node.cos * ls.forward_m - node.sin * ls.left_m,
        node.y_m + node.sin * ls.forward_m + node.cos * ls.left_m,
    )
}

fn breakdown(j: &Terms, w: &CostWeights) -> CostBreakdown {
    CostBreakdown {
        length_m: j.length_m,
        smoothness_rad: j.smoothness_rad,
        clearance: j.clearance,
        traffic_rule_m2: j.traffic_rule_m2,
        total: j.cost(w),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn planner() -> Planner {
        Planner::new(PlannerSettings::default(), &VehicleGeometry::default())
            .expect("valid defaults")
    }

    #[test]
    fn heuristic_reference_values() {
        let goal = GoalRegion::paper_goal();
        let w = CostWeights::default();
        // Straight below the goal: distance to y = 20.25.
        let h = heuristic(&Pose::new(2.0, -22.0, FRAC_PI_2), &goal, &w);
        assert!((h - 42.25).abs() < 1e-12);
        // Inside the goal area, heading off by 0.5 rad: only the turn beyond π/16 counts.
        let h = heuristic(&Pose::new(2.0, 21.0, FRAC_PI_2 + 0.5), &goal, &w);
        assert!((h - 5.0 * (0.5 - PI / 16.0)).abs() < 1e-12);
        assert_eq!(heuristic(&Pose::new(2.0, 21.0, FRAC_PI_2), &goal, &w), 0.0);
        // With w2 = 0 the turn is free; w4 = inf never enters h.
        let w0 = CostWeights {
            smoothness: 0.0,
            ..w
        };
        assert_eq!(
            heuristic(&Pose::new(2.0, 21.0, -FRAC_PI_2), &goal, &w0),
            0.0
        );
    }

    #[test]
    fn weighted_inf_times_zero_is_zero() {
        assert_eq!(weighted(f64::INFINITY, 0.0), 0.0);
        assert_eq!(weighted(2.0, 3.0), 6.0);
    }

    #[test]
    fn open_set_pops_smallest_f_then_smallest_h_then_oldest() {
        let mut heap = BinaryHeap::new();
        for (f, h, node) in [(5.0, 1.0, 0), (4.0, 2.0, 1), (4.0, 1.0, 3), (4.0, 1.0, 2)] {
            heap.push(OpenEntry { f, h, node });
        }
        let order: Vec<u32> = std::iter::from_fn(|| heap.pop().map(|e| e.node)).collect();
        assert_eq!(order, [2, 3, 1, 0]);
    }

    #[test]
    fn grid_cells_separate_position_and_heading() {
        let grid = Grid {
            min_x_m: -4.0,
            min_y_m: -30.0,
            inv_res: 2.0,
            nx: 17,
            ny: 121,
            bins: 72,
        };
        let a = grid.index(2.0, 0.0, FRAC_PI_2);
        assert_eq!(a, grid.index(2.2, 0.2, FRAC_PI_2 + 0.05));
        assert_ne!(a, grid.index(2.6, 0.0, FRAC_PI_2));
        assert_ne!(a, grid.index(2.0, 0.6, FRAC_PI_2));
        assert_ne!(a, grid.index(2.0, 0.0, FRAC_PI_2 + 0.1));
        // Headings a full turn apart share a cell; out-of-grid positions are clamped.
        assert_eq!(grid.index(2.0, 0.0, -0.1), grid.index(2.0, 0.0, TAU - 0.1));
        assert!(grid.index(1e3, 1e3, 0.0) < 17 * 121 * 72);
    }

    #[test]
    fn stale_cells_from_an_earlier_search_are_ignored() {
        // Two different searches on one planner, then the first again: same result as a
        // fresh planner (closed cells of the second search must not leak).
        let map = PlanningMap::paper_road();
        let req = PlanRequest {
            start: Pose::new(2.0, -22.0, FRAC_PI_2),
            start_speed_mps: 1.4,
            goal: GoalRegion::paper_goal(),
            map: &map,
            obstacles: &[],
            weights: CostWeights::default(),
            timing: TimingModel::default(),
        };
        let other = PlanRequest {
            start: Pose::new(1.5, -10.0, FRAC_PI_2 + 0.3),
            weights: PlannerSettings::default().replan_weights(),
            ..req
        };
        let mut p = planner();
        let first = p.plan(&req).expect("valid");
        p.plan(&other).expect("valid");
        let again = p.plan(&req).expect("valid");
        assert_eq!(first.path, again.path);
        assert_eq!(first.stats.expanded, again.stats.expanded);
    }

    #[test]
    fn start_inside_the_goal_is_a_found_empty_path() {
        let map = PlanningMap::paper_road();
        let req = PlanRequest {
            start: Pose::new(2.0, 21.0, FRAC_PI_2 + 0.1),
            start_speed_mps: 0.0,
            goal: GoalRegion::paper_goal(),
            map: &map,
            obstacles: &[],
            weights: CostWeights::default(),
            timing: TimingModel::default(),
        };
        let outcome = planner().plan(&req).expect("valid");
        assert_eq!(outcome.status, PlanStatus::Found);
        let path = outcome.path.expect("path");
        assert_eq!(path.points().len(), 1);
        assert_eq!(path.length_m(), 0.0);
        assert!(path.segments().is_empty());
        assert_eq!(outcome.cost.map(|c| c.total), Some(0.0));
        assert_eq!(outcome.stats.expanded, 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Along any chain of primitives from any state, h(start) <= cost so far + h(here);
        /// where the chain enters the goal region, h(start) <= its cost (admissibility). The
        /// chain's cost counts only length and smoothness: the other terms only add.
        #[test]
        fn heuristic_never_overestimates_along_primitive_chains(
            x in -3.0..3.0f64,
            y in -25.0..25.0f64,
            heading in -PI..PI,
            chain in proptest::collection::vec(0usize..9, 1..10),
        ) {
            let planner = planner();
            let goal = GoalRegion::paper_goal();
            let w = PlannerSettings::default().replan_weights();
            let start = Pose::new(x, y, heading);
            let h0 = heuristic(&start, &goal, &w);
            let mut pose = start;
            let mut cost = 0.0;
            'chain: for p in chain {
                let prim = &planner.primitives()[p];
                for ls in &prim.samples[1..] {
                    let here = prim.pose_at(&pose, ls);
                    let so_far = cost
                        + w.length * ls.s_m
                        + w.smoothness * ls.heading_change_rad.abs();
                    prop_assert!(h0 <= so_far + heuristic(&here, &goal, &w) + 1e-9);
                    if goal.contains(&here) {
                        prop_assert!(h0 <= so_far + 1e-9, "h {} > cost {}", h0, so_far);
                        break 'chain;
                    }
                }
                cost += w.length * prim.length_m
                    + w.smoothness * (prim.curvature_per_m * prim.length_m).abs();
                pose = prim.end_pose(&pose);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]

        /// From random states on the paper's road, the cost A* finds is never below h(start).
        #[test]
        fn heuristic_never_exceeds_the_found_cost(
            x in -2.5..2.5f64,
            y in -25.0..15.0f64,
            heading_offset in -1.0..1.0f64,
        ) {
            let settings = PlannerSettings {
                max_expansions: 3_000,
                ..PlannerSettings::default()
            };
            let mut planner =
                Planner::new(settings, &VehicleGeometry::default()).expect("valid settings");
            let map = PlanningMap::paper_road();
            let req = PlanRequest {
                start: Pose::new(x, y, FRAC_PI_2 + heading_offset),
                start_speed_mps: 1.4,
                goal: GoalRegion::paper_goal(),
                map: &map,
                obstacles: &[],
                weights: PlannerSettings::default().replan_weights(),
                timing: TimingModel::default(),
            };
            let outcome = planner.plan(&req).expect("valid request");
            if let Some(cost) = outcome.cost {
                let h = heuristic(&req.start, &req.goal, &req.weights);
                prop_assert!(h <= cost.total + 1e-9, "h {} > cost {}", h, cost.total);
            }
        }
    }
}
