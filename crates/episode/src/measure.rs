//! What a person would measure between the ego and another road user, at one instant: the
//! gap between the bodies (not between reference points), how far apart they are along and
//! across the road, how fast they close, when they would touch, and how they stand to each
//! other (ahead, behind, alongside; with the traffic, oncoming, crossing; in the ego's lane).
//! "Along" and "across" are the road's own coordinates (arc length, offset from the centre
//! line), asked of the road, so the measures hold on a road of any direction.

use reasonable_base::geom::{Point, Vec2, convex_polygons_distance, time_to_contact};
use reasonable_sim::agent::{AgentState, Travel};
use reasonable_sim::road::Road;

/// How far ahead a collision course counts for the time to contact, s; beyond it: none.
pub const TTC_HORIZON_S: f64 = 10.0;

/// The ego as the measurements need it.
#[derive(Debug, Clone, Copy)]
pub struct EgoBody<'a> {
    /// The body box's corners.
    pub corners: &'a [Point; 4],
    /// The reference point (rear axle).
    pub reference: Point,
    pub velocity_mps: Vec2,
    /// The lateral bounds of the lane the ego's reference point is in, as offsets from the
    /// centre line (`None`: off the carriageway).
    pub lane_offsets_m: Option<(f64, f64)>,
}

/// One agent measured against the ego. Distances in m, speeds in m/s, times in s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentMeasures {
    /// The least distance between the two bodies (0 when they touch).
    pub clearance: f64,
    /// The gap across the road between the bodies' lateral extents (0 when they overlap
    /// across the road, e.g. one behind the other in a lane).
    pub lateral_clearance: f64,
    /// The bumper-to-bumper gap along the road (0 while alongside).
    pub gap: f64,
    /// The paper's distance: from the ego's reference point (rear axle) to the agent's (a
    /// cyclist's rear wheel).
    pub ref_distance: f64,
    /// Along the road from the ego's reference point to the agent's, positive while the
    /// agent's is ahead (the paper's "behind the cyclist" is `ref_gap > 0`).
    pub ref_gap: f64,
    /// The length of the difference of the two velocities.
    pub relative_speed: f64,
    /// When the bodies would touch if both kept their velocities (0: touching now; infinite:
    /// not within [`TTC_HORIZON_S`]).
    pub ttc: f64,
    pub agent_speed: f64,
    /// The agent's body is wholly ahead of the ego's front along the road.
    pub ahead: bool,
    /// Wholly behind the ego's rear.
    pub behind: bool,
    /// Neither: the bodies overlap along the road.
    pub alongside: bool,
    pub same_direction: bool,
    pub oncoming: bool,
    pub crossing: bool,
    /// Some of the agent's body is on the carriageway.
    pub on_road: bool,
    /// Some of the agent's body is across the ego's lane.
    pub in_ego_lane: bool,
    /// Ahead, going the same way, in the ego's lane: the ego follows it.
    pub following: bool,
}

fn extent(corners: &[Point], along: impl Fn(&Point) -> f64) -> (f64, f64) {
    corners
        .iter()
        .map(along)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

impl AgentMeasures {
    /// Measures the agent at `state` with body `corners` against the ego, on `road`.
    pub fn of(
        ego: &EgoBody<'_>,
        state: &AgentState,
        corners: &[Point; 4],
        road: &Road,
    ) -> AgentMeasures {
        // Along (s) and across (offset from the centre line) the road.
        let along = |p: &Point| road.along_m(*p);
        let across = |p: &Point| road.offset_from_centre_m(*p);
        let (e_s0, e_s1) = extent(ego.corners, along);
        let (e_d0, e_d1) = extent(ego.corners, across);
        let (a_s0, a_s1) = extent(corners, along);
        let (a_d0, a_d1) = extent(corners, across);
        let ahead = a_s0 > e_s1;
        let behind = a_s1 < e_s0;
        let travel = state.travel_on(road);
        let overlaps = |lo: f64, hi: f64| a_d1 >= lo && a_d0 <= hi;
        let in_ego_lane = ego.lane_offsets_m.is_some_and(|(lo, hi)| overlaps(lo, hi));
        let half_width_m = road.half_width_m();
        let velocity = state.velocity_mps();
        AgentMeasures {
            clearance: convex_polygons_distance(ego.corners, corners),
            lateral_clearance: (a_d0 - e_d1).max(e_d0 - a_d1).max(0.0),
            gap: (a_s0 - e_s1).max(e_s0 - a_s1).max(0.0),
            ref_distance: (state.pose.position() - ego.reference).norm(),
            ref_gap: along(&state.pose.position()) - along(&ego.reference),
            relative_speed: (velocity - ego.velocity_mps).norm(),
            ttc: time_to_contact(
                ego.corners,
                ego.velocity_mps,
                corners,
                velocity,
                TTC_HORIZON_S,
            )
            .unwrap_or(f64::INFINITY),
            agent_speed: state.speed_mps,
            ahead,
            behind,
            alongside: !ahead && !behind,
            same_direction: travel == Travel::WithTraffic,
            oncoming: travel == Travel::Oncoming,
            crossing: travel == Travel::Crossing,
            on_road: overlaps(-half_width_m, half_width_m),
            in_ego_lane,
            following: ahead && travel == Travel::WithTraffic && in_ego_lane,
        }
    }

    /// Every measurement whose value is not a number, at NaN (no such agent).
    pub fn none() -> AgentMeasures {
        AgentMeasures {
            clearance: f64::NAN,
            lateral_clearance: f64::NAN,
            gap: f64::NAN,
            ref_distance: f64::NAN,
            ref_gap: f64::NAN,
            relative_speed: f64::NAN,
            ttc: f64::NAN,
            agent_speed: f64::NAN,
            ahead: false,
            behind: false,
            alongside: false,
            same_direction: false,
            oncoming: false,
            crossing: false,
            on_road: false,
            in_ego_lane: false,
            following: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_sim::agent::AgentSettings;
    use reasonable_sim::world::World;

    fn ego_body(world: &World) -> ([Point; 4], Point, Vec2) {
        let e = &world.ego;
        (
            world.ego_corners(),
            e.pose().position(),
            e.pose().forward() * e.speed_mps,
        )
    }

    #[test]
    fn the_papers_start_measured_as_a_person_would() {
        let world = World::paper();
        let (corners, reference, velocity_mps) = ego_body(&world);
        let ego = EgoBody {
            corners: &corners,
            reference,
            velocity_mps,
            lane_offsets_m: Some((0.0, 4.0)),
        };
        let m = AgentMeasures::of(
            &ego,
            &world.agent_states[0],
            &world.agent_corners(0),
            &world.road,
        );
        // Rear axle at y = -22, the front bumper 3.18 m ahead; the cyclist's rear wheel at
        // -12.3: 9.7 m between reference points, 6.52 m between the bodies.
        assert!((m.ref_distance - 9.7).abs() < 1e-9);
        assert!((m.ref_gap - 9.7).abs() < 1e-9);
        assert!((m.clearance - 6.52).abs() < 1e-9, "{}", m.clearance);
        assert!((m.gap - 6.52).abs() < 1e-9);
        assert_eq!(m.lateral_clearance, 0.0);
        assert!(m.ahead && !m.behind && !m.alongside);
        assert!(m.same_direction && m.in_ego_lane && m.following && m.on_road);
        // Both at 5 km/h: never closer.
        assert!(m.relative_speed.abs() < 1e-12);
        assert_eq!(m.ttc, f64::INFINITY);
    }

    #[test]
    fn passing_alongside_and_oncoming() {
        let world = World::paper();
        let (mut corners, reference, _) = ego_body(&world);
        // The ego's body 1.5 m to the left of the cyclist's, alongside it: its right edge
        // (x = 3 at the start) moved to the cyclist's left edge (1.775) less 1.5 m.
        let cyclist = world.agent_states[0];
        let shift = Vec2::new((1.775 - 1.5) - 3.0, cyclist.pose.y_m + 22.0);
        for c in &mut corners {
            *c += shift;
        }
        let ego = EgoBody {
            corners: &corners,
            reference: reference + shift,
            velocity_mps: Vec2::new(0.0, 5.0),
            lane_offsets_m: Some((-4.0, 0.0)),
        };
        let m = AgentMeasures::of(&ego, &cyclist, &world.agent_corners(0), &world.road);
        assert!(m.alongside && !m.following && !m.in_ego_lane);
        assert!(
            (m.lateral_clearance - 1.5).abs() < 1e-9,
            "{}",
            m.lateral_clearance
        );
        assert!((m.clearance - 1.5).abs() < 1e-9);
        assert_eq!(m.gap, 0.0);
        // An oncoming car 40 m ahead in the ego's (now oncoming) lane, both at 10 m/s.
        let car = AgentSettings {
            id: "car1".into(),
            kind: reasonable_sim::agent::AgentKind::Car,
            x_m: ego.reference.x,
            y_m: ego.reference.y + 40.0,
            heading_deg: -90.0,
            speed_kmh: 36.0,
            ..AgentSettings::default()
        }
        .agent();
        let state = car.state_at(0.0);
        let ego = EgoBody {
            velocity_mps: Vec2::new(0.0, 10.0),
            ..ego
        };
        let m = AgentMeasures::of(&ego, &state, &car.corners(&state), &world.road);
        assert!(m.oncoming && !m.following && m.in_ego_lane);
        // The car's box extends 4.5 m towards the ego from its reference point; the ego's
        // front is 3.18 m ahead of its rear axle: 40 - 4.5 - 3.18 = 32.32 m, closing at 20 m/s.
        assert!((m.gap - 32.32).abs() < 1e-9, "{}", m.gap);
        assert!((m.ttc - 32.32 / 20.0).abs() < 1e-9, "{}", m.ttc);
        assert!((m.relative_speed - 20.0).abs() < 1e-9);
    }
}
