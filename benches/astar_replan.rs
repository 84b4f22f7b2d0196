//! `astar_replan`: the A* search of the paper's replan. The ego's rear axle at (2.0, -5.5)
//! heading π/2 at 1.4 m/s, the cyclist's rear wheel at (2.0, 4.1) moving +y at 1.389 m/s
//! (predicted over 7 s), the oncoming lane passable at w4 = 2, the paper's goal region.
//! Target <= 20 ms, goal <= 2 ms per search. Also the initial straight plan for reference.

use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use reasonable_base::body::VehicleGeometry;
use reasonable_base::geom::{Aabb, Pose, Vec2};
use reasonable_plan::{
    CostWeights, GoalRegion, Obstacle, PlanRequest, PlanStatus, Planner, PlannerSettings,
    PlanningMap, TimingModel,
};

fn bench_astar(c: &mut Criterion) {
    let settings = PlannerSettings::default();
    let replan_weights = settings.replan_weights();
    let mut planner = Planner::new(settings, &VehicleGeometry::default()).expect("valid defaults");
    let map = PlanningMap::paper_road();
    let cyclist = [Obstacle::Moving {
        box_at_t0: Aabb {
            min_x_m: 2.0 - 0.225,
            max_x_m: 2.0 + 0.225,
            min_y_m: 4.1,
            max_y_m: 4.1 + 1.64,
        },
        velocity_mps: Vec2::new(0.0, 1.389),
        from_s: 0.0,
        horizon_s: 7.0,
    }];
    let replan = PlanRequest {
        start: Pose::new(2.0, -5.5, FRAC_PI_2),
        start_speed_mps: 1.4,
        goal: GoalRegion::paper_goal(),
        map: &map,
        obstacles: &cyclist,
        weights: replan_weights,
        timing: TimingModel::default(),
    };
    let initial = PlanRequest {
        start: Pose::new(2.0, -22.0, FRAC_PI_2),
        start_speed_mps: 1.389,
        obstacles: &[],
        weights: CostWeights::default(),
        ..replan
    };
    for (name, req) in [("replan", &replan), ("initial", &initial)] {
        let outcome = planner.plan(req).expect("valid request");
        assert_eq!(outcome.status, PlanStatus::Found, "{name}");
        eprintln!(
            "{name}: expanded {} generated {} cost {:.3}",
            outcome.stats.expanded,
            outcome.stats.generated,
            outcome.cost.map_or(f64::NAN, |c| c.total)
        );
    }

    c.bench_function("astar_replan", |b| {
        b.iter(|| planner.plan(black_box(&replan)))
    });
    c.bench_function("astar_initial", |b| {
        b.iter(|| planner.plan(black_box(&initial)))
    });
}

criterion_group!(benches, bench_astar);
criterion_main!(benches);
