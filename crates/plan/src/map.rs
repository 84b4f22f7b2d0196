//! What the planner plans in: the map (drivable bounds, non-drivable areas, traffic-rule
//! regions, search bounds), obstacles (static, or moving with constant-velocity prediction),
//! the goal region, and the collision check of one pose against them.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

use reasonable_base::geom::{Aabb, Point, Pose, Vec2, angle_diff};
use reasonable_base::settings::{SettingError, Validator};

use reasonable_base::body::VehicleGeometry;

/// The static world of a search, in the world frame (x lateral, y along the road).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanningMap {
    /// Lateral edges of the drivable surface, metres: every collision circle must stay
    /// within `[drivable_min_x_m + r, drivable_max_x_m - r]`.
    pub drivable_min_x_m: f64,
    pub drivable_max_x_m: f64,
    /// Longitudinal search bounds for the reference point (rear axle), metres. The road's
    /// ends are open: these only bound the search, they are not obstacles.
    pub search_min_y_m: f64,
    pub search_max_y_m: f64,
    /// Areas no collision circle may come closer to than its radius (pavements).
    pub non_drivable: Vec<Aabb>,
    /// Areas the traffic rules keep the ego out of (the oncoming lane): the body's intrusion
    /// into them is `J_traffic_rule`, weighted by w4 (`inf`: forbidden).
    pub traffic_rule_regions: Vec<Aabb>,
}

impl PlanningMap {
    /// The paper's road: two lanes of `lane_width_m` either side of the centre line x = 0,
    /// the ego's own lane at x > 0, pavements of `pavement_width_m` beyond both edges, the
    /// oncoming lane as the traffic-rule region; everything spans the search bounds in y.
    pub fn two_lane_road(
        lane_width_m: f64,
        pavement_width_m: f64,
        search_min_y_m: f64,
        search_max_y_m: f64,
    ) -> Self {
        let band = |min_x_m: f64, max_x_m: f64| Aabb {
            min_x_m,
            max_x_m,
            min_y_m: search_min_y_m,
            max_y_m: search_max_y_m,
        };
        Self {
            drivable_min_x_m: -lane_width_m,
            drivable_max_x_m: lane_width_m,
            search_min_y_m,
            search_max_y_m,
            non_drivable: vec![
                band(lane_width_m, lane_width_m + pavement_width_m),
                band(-lane_width_m - pavement_width_m, -lane_width_m),
            ],
            traffic_rule_regions: vec![band(-lane_width_m, 0.0)],
        }
    }

    /// The paper's experiment: 4 m lanes, 3 m pavements, search over y in [-30, 30] (the
    /// road is y in [-22, 22]; the goal region reaches y = 23.75).
    pub fn paper_road() -> Self {
        Self::two_lane_road(4.0, 3.0, -30.0, 30.0)
    }

    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        check_interval(
            &mut v,
            "drivable_min_x_m",
            self.drivable_min_x_m,
            self.drivable_max_x_m,
        );
        check_interval(
            &mut v,
            "search_min_y_m",
            self.search_min_y_m,
            self.search_max_y_m,
        );
        for (i, b) in self.non_drivable.iter().enumerate() {
            check_box(&mut v, &format!("non_drivable[{i}]"), b);
        }
        for (i, b) in self.traffic_rule_regions.iter().enumerate() {
            check_box(&mut v, &format!("traffic_rule_regions[{i}]"), b);
        }
        v.finish()
    }
}

/// Largest coordinate magnitude accepted anywhere in a plan request, metres.
pub const MAX_COORDINATE_M: f64 = 1.0e5;

fn check_interval(v: &mut Validator, key: &str, min: f64, max: f64) {
    v.check_range(key, min, -MAX_COORDINATE_M, MAX_COORDINATE_M);
    v.check_range(
        &key.replace("min", "max"),
        max,
        -MAX_COORDINATE_M,
        MAX_COORDINATE_M,
    );
    if min.is_finite() && max.is_finite() && min >= max {
        v.push(
            SettingError::new(
                key,
                format!("{min} is not below {}", key.replace("min", "max")),
            )
            .with_allowed("min < max"),
        );
    }
}

fn check_box(v: &mut Validator, key: &str, b: &Aabb) {
    check_interval(v, &format!("{key}.min_x_m"), b.min_x_m, b.max_x_m);
    check_interval(v, &format!("{key}.min_y_m"), b.min_y_m, b.max_y_m);
}

/// Something the ego's collision circles must keep their radius away from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// A box that does not move.
    Static(Aabb),
    /// A box moving at constant velocity: at time t (seconds after the request's start) it
    /// is `box_at_t0` translated by `velocity_mps * t`. The prediction holds for t in
    /// [from_s, horizon_s] (a piece of a route holds from its start; a constant-velocity
    /// agent from 0). Beyond the horizon the obstacle is unknown, and a sample whose time
    /// window lies wholly outside the interval is not checked against it. That is optimistic, but the
    /// alternatives are worse: holding the obstacle at its last predicted box blocks its lane
    /// for good, and sweeping it on to infinity blocks the lane ahead of it entirely. Use a
    /// horizon that covers the plan: the paper's 7 s covers its replan, which reaches the
    /// goal about 6 s after the start.
    Moving {
        box_at_t0: Aabb,
        velocity_mps: Vec2,
        from_s: f64,
        horizon_s: f64,
    },
}

impl Obstacle {
    /// The region the obstacle may occupy at some time in `[t_from_s, t_to_s]`, clipped to
    /// its prediction horizon; `None` when that interval lies wholly beyond the horizon. For
    /// a moving box this is the box spanning its two end positions, which contains every
    /// position in between (the motion is a straight line).
    pub fn occupancy(&self, t_from_s: f64, t_to_s: f64) -> Option<Aabb> {
        match self {
            Obstacle::Static(b) => Some(*b),
            Obstacle::Moving {
                box_at_t0,
                velocity_mps,
                from_s,
                horizon_s,
            } => {
                let t0 = t_from_s.max(*from_s);
                let t1 = t_to_s.min(*horizon_s);
                if !matches!(t0.partial_cmp(&t1), Some(Ordering::Less | Ordering::Equal)) {
                    return None;
                }
                let (dx0, dx1) = (velocity_mps.x * t0, velocity_mps.x * t1);
                let (dy0, dy1) = (velocity_mps.y * t0, velocity_mps.y * t1);
                Some(Aabb {
                    min_x_m: box_at_t0.min_x_m + dx0.min(dx1),
                    max_x_m: box_at_t0.max_x_m + dx0.max(dx1),
                    min_y_m: box_at_t0.min_y_m + dy0.min(dy1),
                    max_y_m: box_at_t0.max_y_m + dy0.max(dy1),
                })
            }
        }
    }

    /// The obstacle widened by `margin_m` on each side across the road (x): the room a pass
    /// must leave. Along the road it is unchanged, so an ego close behind it is not blocked.
    pub fn widened(&self, margin_m: f64) -> Obstacle {
        let widen = |b: &Aabb| Aabb {
            min_x_m: b.min_x_m - margin_m,
            max_x_m: b.max_x_m + margin_m,
            ..*b
        };
        match self {
            Obstacle::Static(b) => Obstacle::Static(widen(b)),
            Obstacle::Moving {
                box_at_t0,
                velocity_mps,
                from_s,
                horizon_s,
            } => Obstacle::Moving {
                box_at_t0: widen(box_at_t0),
                velocity_mps: *velocity_mps,
                from_s: *from_s,
                horizon_s: *horizon_s,
            },
        }
    }

    fn validate(&self, key: &str, v: &mut Validator) {
        match self {
            Obstacle::Static(b) => check_box(v, key, b),
            Obstacle::Moving {
                box_at_t0,
                velocity_mps,
                from_s,
                horizon_s,
            } => {
                check_box(v, &format!("{key}.box_at_t0"), box_at_t0);
                v.check_range(&format!("{key}.from_s"), *from_s, 0.0, 1e6);
                v.check_range(&format!("{key}.velocity_mps.x"), velocity_mps.x, -1e3, 1e3);
                v.check_range(&format!("{key}.velocity_mps.y"), velocity_mps.y, -1e3, 1e3);
                v.check_range(&format!("{key}.horizon_s"), *horizon_s, 0.0, 1e6);
            }
        }
    }
}

pub(crate) fn validate_obstacles(obstacles: &[Obstacle], v: &mut Validator) {
    for (i, o) in obstacles.iter().enumerate() {
        o.validate(&format!("obstacles[{i}]"), v);
    }
}

/// Where the search may end: the rear axle inside `area` with a heading within the tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalRegion {
    pub area: Aabb,
    pub heading_rad: f64,
    pub heading_tolerance_rad: f64,
}

impl GoalRegion {
    /// The paper's goal: the car's 2.0 x 3.5 m box centred at (2.0, 22.0), heading π/2 ± π/16.
    pub fn paper_goal() -> Self {
        Self {
            area: Aabb {
                min_x_m: 1.0,
                max_x_m: 3.0,
                min_y_m: 20.25,
                max_y_m: 23.75,
            },
            heading_rad: std::f64::consts::FRAC_PI_2,
            heading_tolerance_rad: std::f64::consts::PI / 16.0,
        }
    }

    pub fn contains(&self, pose: &Pose) -> bool {
        self.area.contains(pose.position())
            && angle_diff(pose.heading_rad, self.heading_rad).abs() <= self.heading_tolerance_rad
    }

    pub(crate) fn validate(&self, key: &str, v: &mut Validator) {
        check_box(v, &format!("{key}.area"), &self.area);
        v.check_range(&format!("{key}.heading_rad"), self.heading_rad, -1e3, 1e3);
        v.check_range(
            &format!("{key}.heading_tolerance_rad"),
            self.heading_tolerance_rad,
            0.0,
            std::f64::consts::PI,
        );
    }
}

/// The result of checking one pose at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseCheck {
    /// No collision. `clearance_m`: the smallest gap between a collision circle and an
    /// obstacle (static or moving, not the map), metres; infinite when no obstacle is known.
    Free { clearance_m: f64 },
    /// The reference point is outside the longitudinal search bounds.
    OutOfSearchBounds,
    /// A collision circle crosses the drivable surface's lateral edge.
    OffRoad,
    /// A collision circle is closer than its radius to `map.non_drivable[index]`.
    NonDrivable { index: usize },
    /// A collision circle is closer than its radius to `obstacles[index]`.
    Obstacle { index: usize },
}

impl PoseCheck {
    pub fn is_free(&self) -> bool {
        matches!(self, PoseCheck::Free { .. })
    }
}

/// Checks the ego's collision circles at `pose` against the map and the obstacles, moving
/// ones as predicted over `[time_s - time_margin_s, time_s + time_margin_s]`.
pub fn check_pose(
    geometry: &VehicleGeometry,
    map: &PlanningMap,
    obstacles: &[Obstacle],
    pose: &Pose,
    time_s: f64,
    time_margin_s: f64,
) -> PoseCheck {
    let (sin, cos) = pose.heading_rad.sin_cos();
    check_pose_with(
        geometry,
        map,
        obstacles,
        pose.x_m,
        pose.y_m,
        cos,
        sin,
        time_s,
        time_margin_s,
    )
}

/// [`check_pose`] with the heading's cosine and sine already known (the search's hot path).
#[allow(clippy::too_many_arguments)]
pub(crate) fn check_pose_with(
    geometry: &VehicleGeometry,
    map: &PlanningMap,
    obstacles: &[Obstacle],
    x_m: f64,
    y_m: f64,
    cos: f64,
    sin: f64,
    time_s: f64,
    time_margin_s: f64,
) -> PoseCheck {
    if y_m < map.search_min_y_m || y_m > map.search_max_y_m {
        return PoseCheck::OutOfSearchBounds;
    }
    let circles = geometry.collision_circles_with(x_m, y_m, cos, sin);
    let r = circles.radius_m;
    for &c in circles.centres() {
        if c.x < map.drivable_min_x_m + r || c.x > map.drivable_max_x_m - r {
            return PoseCheck::OffRoad;
        }
        for (index, area) in map.non_drivable.iter().enumerate() {
            if distance_sq(area, c) < r * r {
                return PoseCheck::NonDrivable { index };
            }
        }
    }
    let mut clearance_m = f64::INFINITY;
    for (index, obstacle) in obstacles.iter().enumerate() {
        let Some(occupied) = obstacle.occupancy(time_s - time_margin_s, time_s + time_margin_s)
        else {
            continue;
        };
        for &c in circles.centres() {
            let d2 = distance_sq(&occupied, c);
            if d2 < r * r {
                return PoseCheck::Obstacle { index };
            }
            clearance_m = clearance_m.min(d2.sqrt() - r);
        }
    }
    PoseCheck::Free { clearance_m }
}

/// Squared distance from `p` to the box (0 inside): comparing squares against r² spares the
/// hot path a `hypot` per circle and area.
#[inline]
fn distance_sq(b: &Aabb, p: Point) -> f64 {
    let dx = (b.min_x_m - p.x).max(0.0).max(p.x - b.max_x_m);
    let dy = (b.min_y_m - p.y).max(0.0).max(p.y - b.max_y_m);
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn cyclist() -> Obstacle {
        Obstacle::Moving {
            box_at_t0: Aabb {
                min_x_m: 1.775,
                max_x_m: 2.225,
                min_y_m: 4.1,
                max_y_m: 5.74,
            },
            velocity_mps: Vec2::new(0.0, 1.389),
            from_s: 0.0,
            horizon_s: 7.0,
        }
    }

    #[test]
    fn paper_road_layout() {
        let map = PlanningMap::paper_road();
        assert_eq!(map.validate(), Ok(()));
        assert_eq!((map.drivable_min_x_m, map.drivable_max_x_m), (-4.0, 4.0));
        assert_eq!(map.non_drivable[0].min_x_m, 4.0);
        assert_eq!(map.non_drivable[0].max_x_m, 7.0);
        assert_eq!(map.non_drivable[1].min_x_m, -7.0);
        assert_eq!(map.traffic_rule_regions[0].max_x_m, 0.0);
    }

    #[test]
    fn map_validation_names_the_bad_keys() {
        let mut map = PlanningMap::paper_road();
        map.search_min_y_m = 40.0;
        map.traffic_rule_regions[0].max_x_m = f64::NAN;
        let keys: Vec<String> = map
            .validate()
            .expect_err("invalid")
            .into_iter()
            .map(|e| e.key)
            .collect();
        assert_eq!(keys, ["search_min_y_m", "traffic_rule_regions[0].max_x_m"]);
    }

    #[test]
    fn moving_occupancy_spans_the_time_window_and_stops_at_the_horizon() {
        let c = cyclist();
        let b = c.occupancy(1.0, 2.0).expect("within horizon");
        assert!((b.min_y_m - (4.1 + 1.389)).abs() < 1e-12);
        assert!((b.max_y_m - (5.74 + 2.0 * 1.389)).abs() < 1e-12);
        assert_eq!((b.min_x_m, b.max_x_m), (1.775, 2.225));
        // Clipped at the horizon, unknown beyond it, and never before t = 0.
        let b = c.occupancy(6.5, 7.5).expect("overlaps the horizon");
        assert!((b.max_y_m - (5.74 + 7.0 * 1.389)).abs() < 1e-12);
        assert_eq!(c.occupancy(7.1, 8.0), None);
        let b = c.occupancy(-1.0, 0.0).expect("at t0");
        assert_eq!(b.min_y_m, 4.1);
    }

    #[test]
    fn pose_check_against_pavements_road_edges_and_obstacles() {
        let geometry = VehicleGeometry::default();
        let map = PlanningMap::paper_road();
        let up = |x: f64, y: f64| Pose::new(x, y, FRAC_PI_2);
        // Lane centre: free; nothing known, infinite clearance.
        assert_eq!(
            check_pose(&geometry, &map, &[], &up(2.0, 0.0), 0.0, 0.5),
            PoseCheck::Free {
                clearance_m: f64::INFINITY
            }
        );
        // Circles within 1.414 m of the right pavement (x >= 4) from x > 2.586.
        assert!(check_pose(&geometry, &map, &[], &up(2.58, 0.0), 0.0, 0.5).is_free());
        assert_eq!(
            check_pose(&geometry, &map, &[], &up(2.6, 0.0), 0.0, 0.5),
            PoseCheck::OffRoad
        );
        // With the road edge moved out, the pavement itself is what collides.
        let mut wide = map.clone();
        wide.drivable_max_x_m = 10.0;
        assert_eq!(
            check_pose(&geometry, &wide, &[], &up(2.6, 0.0), 0.0, 0.5),
            PoseCheck::NonDrivable { index: 0 }
        );
        // Heading across the road: the front circle reaches the pavement first.
        assert_eq!(
            check_pose(&geometry, &wide, &[], &Pose::new(1.0, 0.0, 0.0), 0.0, 0.5),
            PoseCheck::NonDrivable { index: 0 }
        );
        assert_eq!(
            check_pose(&geometry, &map, &[], &up(2.0, 31.0), 0.0, 0.5),
            PoseCheck::OutOfSearchBounds
        );
        // The cyclist at t = 0 sits 4.1 - 2.18 = 1.92 m ahead of the front circle when the
        // rear axle is at y = 0: gap 1.92 - 1.414.
        let obstacles = [cyclist()];
        match check_pose(&geometry, &map, &obstacles, &up(2.0, 0.0), 0.0, 0.0) {
            PoseCheck::Free { clearance_m } => {
                assert!((clearance_m - (1.92 - 1.414)).abs() < 1e-12)
            }
            other => panic!("expected free, got {other:?}"),
        }
        // Rear axle at y = 1: the front circle (y = 3.18) is 0.92 m from the cyclist at
        // t = 0, a collision; at t = 1 s the cyclist is 1.389 m further on, 2.309 m away;
        // with a 1 s margin the window [0, 2] s includes the colliding t = 0.
        assert_eq!(
            check_pose(&geometry, &map, &obstacles, &up(2.0, 1.0), 0.0, 0.0),
            PoseCheck::Obstacle { index: 0 }
        );
        assert!(check_pose(&geometry, &map, &obstacles, &up(2.0, 1.0), 1.0, 0.0).is_free());
        assert_eq!(
            check_pose(&geometry, &map, &obstacles, &up(2.0, 1.0), 1.0, 1.0),
            PoseCheck::Obstacle { index: 0 }
        );
        // Behind the horizon the cyclist is not known.
        assert!(check_pose(&geometry, &map, &obstacles, &up(2.0, 4.0), 20.0, 0.5).is_free());
        assert_eq!(
            check_pose(&geometry, &map, &obstacles, &up(2.0, 4.0), 0.0, 0.5),
            PoseCheck::Obstacle { index: 0 }
        );
    }

    #[test]
    fn goal_membership_uses_position_and_heading() {
        let goal = GoalRegion::paper_goal();
        assert!(goal.contains(&Pose::new(2.0, 21.0, FRAC_PI_2)));
        assert!(goal.contains(&Pose::new(1.0, 20.25, FRAC_PI_2 + 0.19)));
        assert!(!goal.contains(&Pose::new(2.0, 21.0, FRAC_PI_2 + 0.2)));
        assert!(!goal.contains(&Pose::new(0.9, 21.0, FRAC_PI_2)));
        assert!(!goal.contains(&Pose::new(2.0, 20.0, FRAC_PI_2)));
    }
}
