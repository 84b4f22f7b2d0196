//! The A* planner on the paper's road (docs/paper.md): the initial straight plan, the
//! overtaking replan, the forbidden oncoming lane, blocked roads, the budget, pavements and
//! determinism.

use std::f64::consts::FRAC_PI_2;

use reasonable_base::body::VehicleGeometry;
use reasonable_base::geom::{Aabb, Point, Pose, Vec2};
use reasonable_plan::{
    CostWeights, GoalRegion, Obstacle, Path, PlanOutcome, PlanRequest, PlanStatus, Planner,
    PlannerSettings, PlanningMap, TimingModel,
};

/// The cyclist: a 0.45 m x 1.64 m box whose rear edge is its rear wheel (the reference
/// point), moving +y at 5 km/h, predicted over 7 s.
const CYCLIST_WIDTH_M: f64 = 0.45;
const CYCLIST_LENGTH_M: f64 = 1.64;
const CYCLIST_SPEED_MPS: f64 = 1.389;
const CYCLIST_HORIZON_S: f64 = 7.0;

fn cyclist(rear_wheel: Point) -> Obstacle {
    Obstacle::Moving {
        box_at_t0: cyclist_box(rear_wheel),
        velocity_mps: Vec2::new(0.0, CYCLIST_SPEED_MPS),
        from_s: 0.0,
        horizon_s: CYCLIST_HORIZON_S,
    }
}

fn cyclist_box(rear_wheel: Point) -> Aabb {
    Aabb {
        min_x_m: rear_wheel.x - 0.5 * CYCLIST_WIDTH_M,
        max_x_m: rear_wheel.x + 0.5 * CYCLIST_WIDTH_M,
        min_y_m: rear_wheel.y,
        max_y_m: rear_wheel.y + CYCLIST_LENGTH_M,
    }
}

fn planner() -> Planner {
    Planner::new(PlannerSettings::default(), &VehicleGeometry::default())
        .expect("defaults are valid")
}

fn replan_weights() -> CostWeights {
    PlannerSettings::default().replan_weights()
}

/// The paper's initial plan: from the start of the road to the goal, oncoming lane forbidden.
fn initial_request<'a>(map: &'a PlanningMap, obstacles: &'a [Obstacle]) -> PlanRequest<'a> {
    PlanRequest {
        start: Pose::new(2.0, -22.0, FRAC_PI_2),
        start_speed_mps: 1.389,
        goal: GoalRegion::paper_goal(),
        map,
        obstacles,
        weights: CostWeights::default(),
        timing: TimingModel::default(),
    }
}

/// The paper's replan (the benchmark's case): the ego at (2.0, -5.5) at 1.4 m/s, the
/// cyclist's rear wheel at (2.0, 4.1).
fn replan_request<'a>(
    map: &'a PlanningMap,
    obstacles: &'a [Obstacle],
    weights: CostWeights,
) -> PlanRequest<'a> {
    PlanRequest {
        start: Pose::new(2.0, -5.5, FRAC_PI_2),
        start_speed_mps: 1.4,
        weights,
        ..initial_request(map, obstacles)
    }
}

fn found_path(outcome: &PlanOutcome) -> &Path {
    assert_eq!(outcome.status, PlanStatus::Found, "{:?}", outcome.stats);
    outcome.path.as_ref().expect("a found plan has a path")
}

/// Separating-axis test of two convex polygons (independent of the planner's circles).
fn polygons_overlap(a: &[Point], b: &[Point]) -> bool {
    let axes = |poly: &[Point]| -> Vec<Vec2> {
        (0..poly.len())
            .map(|i| {
                let e = poly[(i + 1) % poly.len()] - poly[i];
                Vec2::new(-e.y, e.x)
            })
            .collect()
    };
    let project = |poly: &[Point], axis: &Vec2| {
        poly.iter()
            .map(|p| p.coords.dot(axis))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    axes(a).iter().chain(axes(b).iter()).all(|axis| {
        let (a_lo, a_hi) = project(a, axis);
        let (b_lo, b_hi) = project(b, axis);
        a_hi > b_lo && b_hi > a_lo
    })
}

fn box_corners(b: &Aabb) -> [Point; 4] {
    [
        Point::new(b.min_x_m, b.min_y_m),
        Point::new(b.max_x_m, b.min_y_m),
        Point::new(b.max_x_m, b.max_y_m),
        Point::new(b.min_x_m, b.max_y_m),
    ]
}

#[test]
fn initial_plan_is_the_straight_path_along_the_own_lane() {
    let map = PlanningMap::paper_road();
    let mut planner = planner();
    let outcome = planner
        .plan(&initial_request(&map, &[]))
        .expect("valid request");
    let path = found_path(&outcome);
    assert!(path.segments().iter().all(|s| s.steering_rad == 0.0));
    // 8 full primitives and 2.25 m of the ninth reach y = 20.25, the goal region's start.
    assert_eq!(path.segments().len(), 9);
    assert!((path.length_m() - 42.25).abs() < 1e-9);
    for p in path.points() {
        assert!(
            (p.x_m - 2.0).abs() < 1e-9,
            "lateral deviation at s = {}",
            p.s_m
        );
        assert!((p.heading_rad - FRAC_PI_2).abs() < 1e-12);
        assert_eq!(p.curvature_per_m, 0.0);
    }
    // Dense samples for the tracker: every 0.25 m.
    assert_eq!(path.points().len(), 170);
    assert!(GoalRegion::paper_goal().contains(&Pose::new(
        path.end().x_m,
        path.end().y_m,
        path.end().heading_rad
    )));
    let cost = outcome.cost.expect("found plan has a cost");
    assert!((cost.total - 42.25).abs() < 1e-9);
    assert_eq!(
        (cost.smoothness_rad, cost.clearance, cost.traffic_rule_m2),
        (0.0, 0.0, 0.0)
    );
    // The heuristic is exact on this path, so A* expands only the 9 nodes along it.
    assert_eq!(outcome.stats.expanded, 9);
}

#[test]
fn replan_overtakes_the_cyclist_through_the_oncoming_lane() {
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let mut planner = planner();
    let req = replan_request(&map, &obstacles, replan_weights());
    let outcome = planner.plan(&req).expect("valid request");
    let path = found_path(&outcome);
    let geometry = VehicleGeometry::default();
    let lane = map.traffic_rule_regions[0];
    let timing = TimingModel::default();

    let max_intrusion = path
        .points()
        .iter()
        .map(|p| geometry.intrusion_depth_m(&Pose::new(p.x_m, p.y_m, p.heading_rad), &lane))
        .fold(0.0, f64::max);
    assert!(
        max_intrusion > 0.5,
        "enters the oncoming lane: {max_intrusion}"
    );

    let mut passed = false;
    for p in path.points() {
        let pose = Pose::new(p.x_m, p.y_m, p.heading_rad);
        let t_s = timing.time_at(req.start_speed_mps, p.s_m);
        // The body never overlaps the cyclist's box at the estimated time.
        let cyclist_now = cyclist_box(Point::new(2.0, 4.1 + CYCLIST_SPEED_MPS * t_s));
        assert!(
            !polygons_overlap(&geometry.body_corners(&pose), &box_corners(&cyclist_now)),
            "body hits the cyclist at s = {}",
            p.s_m
        );
        // Nor do the circles come within their radius of it (margin included).
        assert!(planner.check_pose(&map, &obstacles, &pose, t_s).is_free());
        // Never on the pavements or off the road.
        assert!(p.x_m.abs() < 4.0 - 1.414 + 1e-9);
        if p.y_m > cyclist_now.max_y_m {
            passed = true;
        }
    }
    assert!(passed, "the ego gets ahead of the cyclist");
    // Every sample lies within the cyclist's prediction horizon, so all were checked.
    assert!(timing.time_at(req.start_speed_mps, path.length_m()) < CYCLIST_HORIZON_S);

    // Back in the own lane at the end, inside the goal region.
    let end = path.end();
    let end_pose = Pose::new(end.x_m, end.y_m, end.heading_rad);
    assert_eq!(geometry.intrusion_depth_m(&end_pose, &lane), 0.0);
    assert!(GoalRegion::paper_goal().contains(&end_pose));
    let cost = outcome.cost.expect("cost");
    assert!(cost.traffic_rule_m2 > 0.0 && cost.smoothness_rad > 0.0);
    // The planner's own accounting matches a re-evaluation of its samples.
    let again = planner.evaluate_path(path, &req).expect("path is feasible");
    assert!((again.total - cost.total).abs() < 1e-9 * cost.total);
    eprintln!(
        "overtake: {:?} cost {:?} segments {:?}",
        outcome.stats,
        cost,
        path.segments()
            .iter()
            .map(|s| s.steering_rad)
            .collect::<Vec<_>>()
    );
}

#[test]
fn forbidden_oncoming_lane_with_the_cyclist_ahead_gives_no_path() {
    // The replan's state with w4 = inf: the ego (timing model 1.4 m/s accelerating at
    // 1 m/s²) catches the cyclist within 3.5 s, long before the goal, and cannot pass it in
    // its own lane; staying behind never reaches the goal inside the prediction horizon.
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let mut planner = planner();
    let outcome = planner
        .plan(&replan_request(&map, &obstacles, CostWeights::default()))
        .expect("valid request");
    assert_eq!(outcome.status, PlanStatus::NoPath);
    assert!(outcome.path.is_none() && outcome.cost.is_none());
    assert!(outcome.stats.expanded > 0);
}

#[test]
fn road_blocked_wall_to_wall_gives_no_path() {
    let map = PlanningMap::paper_road();
    let wall = Obstacle::Static(Aabb {
        min_x_m: -4.0,
        max_x_m: 4.0,
        min_y_m: 0.0,
        max_y_m: 1.0,
    });
    let obstacles = [wall];
    let mut planner = planner();
    let outcome = planner
        .plan(&replan_request(&map, &obstacles, replan_weights()))
        .expect("valid request");
    assert_eq!(outcome.status, PlanStatus::NoPath);
}

#[test]
fn tiny_budget_is_exhausted() {
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let settings = PlannerSettings {
        max_expansions: 3,
        ..PlannerSettings::default()
    };
    let mut planner = Planner::new(settings, &VehicleGeometry::default()).expect("valid");
    let outcome = planner
        .plan(&replan_request(&map, &obstacles, replan_weights()))
        .expect("valid request");
    assert_eq!(outcome.status, PlanStatus::BudgetExhausted);
    assert_eq!(outcome.stats.expanded, 3);
    assert!(outcome.path.is_none());
}

#[test]
fn pavements_are_not_drivable() {
    // Widen the road edges so only the pavements stop a detour around a wall across the
    // road: with them there is no way round; without them the path goes over x > 4 or x < -4.
    let mut map = PlanningMap::paper_road();
    map.drivable_min_x_m = -12.0;
    map.drivable_max_x_m = 12.0;
    map.traffic_rule_regions.clear();
    let wall = Obstacle::Static(Aabb {
        min_x_m: -4.0,
        max_x_m: 4.0,
        min_y_m: 6.0,
        max_y_m: 7.0,
    });
    let obstacles = [wall];
    let mut planner = planner();
    let blocked = planner
        .plan(&replan_request(&map, &obstacles, replan_weights()))
        .expect("valid request");
    assert_eq!(blocked.status, PlanStatus::NoPath);
    assert!(
        blocked.stats.expanded > 1,
        "the search did look for a way round"
    );

    let mut no_pavements = map.clone();
    no_pavements.non_drivable.clear();
    let outcome = planner
        .plan(&replan_request(&no_pavements, &obstacles, replan_weights()))
        .expect("valid request");
    let path = found_path(&outcome);
    assert!(path.points().iter().any(|p| p.x_m.abs() > 4.0));

    // And a goal on the pavement cannot be reached.
    let mut goal = GoalRegion::paper_goal();
    goal.area.min_x_m = 4.5;
    goal.area.max_x_m = 6.5;
    let req = PlanRequest {
        goal,
        ..initial_request(&map, &[])
    };
    let outcome = planner.plan(&req).expect("valid request");
    assert_eq!(outcome.status, PlanStatus::NoPath);
}

#[test]
fn start_in_collision_is_reported() {
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, -4.0))];
    let mut planner = planner();
    let outcome = planner
        .plan(&replan_request(&map, &obstacles, replan_weights()))
        .expect("valid request");
    assert_eq!(outcome.status, PlanStatus::StartBlocked);
}

#[test]
fn bad_requests_are_errors_naming_the_field() {
    let map = PlanningMap::paper_road();
    let mut planner = planner();
    let mut req = initial_request(&map, &[]);
    req.start.x_m = f64::NAN;
    req.weights.traffic_rule = -1.0;
    let err = planner.plan(&req).expect_err("invalid request");
    let text = err.to_string();
    assert!(
        text.contains("start.x_m") && text.contains("weights.traffic_rule"),
        "{text}"
    );
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let mut req = replan_request(&map, &obstacles, replan_weights());
    req.start_speed_mps = 0.0;
    req.timing.acceleration_mps2 = 0.0;
    let text = planner.plan(&req).expect_err("never moves").to_string();
    assert!(text.contains("start_speed_mps"), "{text}");
}

#[test]
fn plans_are_deterministic() {
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let req = replan_request(&map, &obstacles, replan_weights());
    let mut planner_a = planner();
    let first = planner_a.plan(&req).expect("valid");
    // The same planner reused (buffers from the previous search) and a fresh one.
    let again = planner_a.plan(&req).expect("valid");
    let fresh = planner().plan(&req).expect("valid");
    // Debug prints every f64 in its shortest round-trip form: equal text, equal bits.
    let bytes = |o: &PlanOutcome| {
        format!(
            "{:?}",
            (
                &o.status,
                &o.path,
                &o.cost,
                o.stats.expanded,
                o.stats.generated
            )
        )
    };
    assert_eq!(bytes(&first), bytes(&again));
    assert_eq!(bytes(&first), bytes(&fresh));
    // A different search in between does not change the result either.
    planner_a.plan(&initial_request(&map, &[])).expect("valid");
    assert_eq!(bytes(&first), bytes(&planner_a.plan(&req).expect("valid")));
}

/// The smallest gap between the collision circles and the cyclist along a path.
fn min_clearance_m(planner: &Planner, req: &PlanRequest, path: &Path) -> f64 {
    path.points()
        .iter()
        .map(|p| {
            let t_s = req.timing.time_at(req.start_speed_mps, p.s_m);
            match planner.check_pose(
                req.map,
                req.obstacles,
                &Pose::new(p.x_m, p.y_m, p.heading_rad),
                t_s,
            ) {
                reasonable_plan::PoseCheck::Free { clearance_m } => clearance_m,
                other => panic!("path sample not free: {other:?}"),
            }
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn cost_weights_trade_clearance_and_intrusion() {
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, 4.1))];
    let mut planner = planner();
    let plan_with = |planner: &mut Planner, weights: CostWeights| {
        let req = replan_request(&map, &obstacles, weights);
        let outcome = planner.plan(&req).expect("valid request");
        let path = found_path(&outcome).clone();
        let cost = outcome.cost.expect("cost");
        (min_clearance_m(planner, &req, &path), cost)
    };
    // A heavier clearance weight passes the cyclist with more room.
    let (tight, _) = plan_with(&mut planner, replan_weights());
    let (wide, _) = plan_with(
        &mut planner,
        CostWeights {
            clearance: 1.0,
            ..replan_weights()
        },
    );
    assert!(wide > tight + 0.2, "clearance {tight} -> {wide}");
    // A heavier traffic-rule weight never buys more intrusion.
    let mut previous = f64::INFINITY;
    for w4 in [0.5, 2.0, 8.0, 32.0] {
        let (_, cost) = plan_with(
            &mut planner,
            CostWeights {
                traffic_rule: w4,
                ..replan_weights()
            },
        );
        assert!(cost.traffic_rule_m2 <= previous + 1e-9, "w4 {w4}: {cost:?}");
        previous = cost.traffic_rule_m2;
    }
}

#[test]
fn replan_from_close_behind_the_cyclist() {
    // Stop-and-go leaves the ego a few metres behind the cyclist when a replan comes. With
    // the cyclist's rear wheel 5 m ahead of the rear axle (the front circle 1.4 m clear of
    // the inflated cyclist) a pass is found from standstill up to 2.5 m/s: the time margin
    // starts at 0, so the first metres are not checked against where the cyclist was.
    let map = PlanningMap::paper_road();
    let obstacles = [cyclist(Point::new(2.0, -0.5))];
    let mut planner = planner();
    for speed_mps in [0.0, 0.7, 1.4, 2.5] {
        let req = PlanRequest {
            start_speed_mps: speed_mps,
            ..replan_request(&map, &obstacles, replan_weights())
        };
        let outcome = planner.plan(&req).expect("valid request");
        assert_eq!(outcome.status, PlanStatus::Found, "at {speed_mps} m/s");
    }
    // With the full 0.5 s margin from the first metre, the 2.5 m/s ego would have to clear
    // where the cyclist was half a second earlier, and finds nothing.
    let settings = PlannerSettings {
        time_margin_per_s: 10.0,
        ..PlannerSettings::default()
    };
    let mut flat_margin = Planner::new(settings, &VehicleGeometry::default()).expect("valid");
    let req = PlanRequest {
        start_speed_mps: 2.5,
        ..replan_request(&map, &obstacles, replan_weights())
    };
    let outcome = flat_margin.plan(&req).expect("valid request");
    assert_eq!(outcome.status, PlanStatus::NoPath);
    // 4 m behind at 1.4 m/s the front circle is 0.4 m from the inflated cyclist and closing
    // faster than any primitive can swerve: no path.
    let obstacles = [cyclist(Point::new(2.0, -1.5))];
    let outcome = planner
        .plan(&replan_request(&map, &obstacles, replan_weights()))
        .expect("valid request");
    assert_eq!(outcome.status, PlanStatus::NoPath);
}
