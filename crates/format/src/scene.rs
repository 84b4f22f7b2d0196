//! What a scene player needs to draw a run beside its records: the road as world-coordinate
//! shapes (surfaces as polygons, markings as polylines), the bodies' boxes, each agent's
//! prediction model and the goal region. The records say where everyone is at each step;
//! the scene says what they look like and how the car predicts them. Nothing here assumes a
//! straight road: a reader draws the shapes it is given and fits its view to `bounds`.
//!
//! [`road_geometry`] is the one place that turns a road into shapes.

use serde::{Deserialize, Serialize};

use reasonable_episode::scenario::Scenario;
use reasonable_sim::agent::{Agent, Motion};
use reasonable_sim::road::Road;

use crate::records::AgentKindView;

/// A point in the world frame, `[x_m, y_m]`.
pub type PointView = [f64; 2];

/// What a surface is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceKind {
    /// A traffic lane (its `direction_rad` says which way traffic goes).
    Lane,
    /// Beside the carriageway, not drivable.
    Pavement,
    /// Where pedestrians cross the carriageway.
    Crossing,
}

/// A piece of ground: a simple polygon in the world frame, m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceView {
    pub kind: SurfaceKind,
    /// For a lane: the direction of its traffic, counter-clockwise from +x, rad.
    pub direction_rad: Option<f64>,
    /// For a lane: its number as the road counts them (the ego's direction 1, 2, ... from the
    /// kerb; oncoming -1, -2, ... from the centre line).
    pub lane: Option<i32>,
    pub polygon: Vec<PointView>,
}

/// What a marking is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkingKind {
    /// Between the two directions of traffic.
    CentreLine,
    /// Between two lanes of one direction.
    LaneLine,
    /// The carriageway's edge (the kerb).
    Edge,
    /// Where traffic stops.
    StopLine,
    /// Where the road's stretch of interest begins or ends (its ends are open).
    RoadEnd,
}

/// How a marking is painted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineStyle {
    Solid,
    Dashed,
    /// Not painted: a boundary a reader may show faintly.
    Dotted,
}

/// A line on the road: a polyline in the world frame, m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkingView {
    pub kind: MarkingKind,
    pub style: LineStyle,
    pub line: Vec<PointView>,
}

/// An axis-aligned box in the world frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundsView {
    pub min_x_m: f64,
    pub min_y_m: f64,
    pub max_x_m: f64,
    pub max_y_m: f64,
}

impl BoundsView {
    fn of<'a>(points: impl IntoIterator<Item = &'a PointView>) -> BoundsView {
        let mut b = BoundsView {
            min_x_m: f64::INFINITY,
            min_y_m: f64::INFINITY,
            max_x_m: f64::NEG_INFINITY,
            max_y_m: f64::NEG_INFINITY,
        };
        for [x, y] in points {
            b.min_x_m = b.min_x_m.min(*x);
            b.min_y_m = b.min_y_m.min(*y);
            b.max_x_m = b.max_x_m.max(*x);
            b.max_y_m = b.max_y_m.max(*y);
        }
        b
    }
}

/// The road as shapes: draw the surfaces in order, then the markings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadGeometryView {
    pub surfaces: Vec<SurfaceView>,
    pub markings: Vec<MarkingView>,
    /// Everything the road covers.
    pub bounds: BoundsView,
}

/// How far the surfaces are drawn beyond the road's stretch of interest (its ends are open:
/// the goal pose may stand past them), m.
const OPEN_END_DRAWN_M: f64 = 20.0;

/// The road's surfaces and markings in the world frame. Today's road is straight along +y
/// (`sim::road`); a road of another shape changes this function only.
pub fn road_geometry(road: &Road) -> RoadGeometryView {
    let s = &road.settings;
    let (y0, y1) = road.y_range_m();
    let (ya, yb) = (y0 - OPEN_END_DRAWN_M, y1 + OPEN_END_DRAWN_M);
    let band = |xa: f64, xb: f64| vec![[xa, ya], [xb, ya], [xb, yb], [xa, yb]];
    let across = |x: f64| vec![[x, ya], [x, yb]];
    let (left, right) = road.drivable_x_m();
    let w = s.pavement_width_m;
    let n = s.lanes_each_way as i32;
    let mut surfaces = Vec::new();
    if w > 0.0 {
        for (xa, xb) in [(left - w, left), (right, right + w)] {
            surfaces.push(SurfaceView {
                kind: SurfaceKind::Pavement,
                direction_rad: None,
                lane: None,
                polygon: band(xa, xb),
            });
        }
    }
    let half_pi = std::f64::consts::FRAC_PI_2;
    for lane in (1..=n).chain((1..=n).map(|i| -i)) {
        if let Some((xa, xb)) = road.lane_x_m(lane) {
            surfaces.push(SurfaceView {
                kind: SurfaceKind::Lane,
                direction_rad: Some(if lane > 0 { half_pi } else { -half_pi }),
                lane: Some(lane),
                polygon: band(xa, xb),
            });
        }
    }
    let mut markings = vec![MarkingView {
        kind: MarkingKind::CentreLine,
        style: LineStyle::Solid,
        line: across(road.centre_line_x_m()),
    }];
    for i in 1..n {
        for side in [-1.0, 1.0] {
            markings.push(MarkingView {
                kind: MarkingKind::LaneLine,
                style: LineStyle::Dashed,
                line: across(road.centre_line_x_m() + side * f64::from(i) * s.lane_width_m),
            });
        }
    }
    for x in [left, right] {
        markings.push(MarkingView {
            kind: MarkingKind::Edge,
            style: LineStyle::Solid,
            line: across(x),
        });
    }
    for y in [y0, y1] {
        markings.push(MarkingView {
            kind: MarkingKind::RoadEnd,
            style: LineStyle::Dotted,
            line: vec![[left - w, y], [right + w, y]],
        });
    }
    let bounds = BoundsView::of(
        surfaces
            .iter()
            .flat_map(|s| &s.polygon)
            .chain(markings.iter().flat_map(|m| &m.line)),
    );
    RoadGeometryView {
        surfaces,
        markings,
        bounds,
    }
}

/// A body box relative to its reference point, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyView {
    pub width_m: f64,
    pub length_m: f64,
    /// How far the box's centre lies ahead of the reference point along the heading, m (the
    /// ego's rear axle; an agent's reference point is the middle of its box's rear edge).
    pub centre_ahead_m: f64,
}

/// How the car predicts an agent's motion, what its planner and decisions assume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictionModel {
    /// Straight on from its state at the time, at its speed (a standing agent stays).
    ConstantVelocity,
    /// Along its declared route (`route`), as scripted.
    Route,
}

/// A timed point of a route, s and m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RouteKnotView {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
}

/// An agent's prediction: a model and how far ahead it is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionView {
    pub model: PredictionModel,
    /// How far ahead the car predicts the agent, s.
    pub horizon_s: f64,
    /// The route's knots (model `route`): linear between them, standing after the last and
    /// before the first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub route: Vec<RouteKnotView>,
}

impl PredictionView {
    fn of(agent: &Agent) -> PredictionView {
        let (model, route) = match &agent.motion {
            // A perturbed agent is predicted at constant velocity: nobody knows its changes.
            Motion::ConstantVelocity(_) | Motion::Perturbed(_) => {
                (PredictionModel::ConstantVelocity, Vec::new())
            }
            Motion::Route(knots) => (
                PredictionModel::Route,
                knots
                    .iter()
                    .map(|k| RouteKnotView {
                        t_s: k.t_s,
                        x_m: k.x_m,
                        y_m: k.y_m,
                    })
                    .collect(),
            ),
        };
        PredictionView {
            model,
            horizon_s: agent.prediction_horizon_s,
            route,
        }
    }
}

/// An agent: who it is, its box and its prediction, which the step records do not repeat.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneAgentView {
    pub id: String,
    pub kind: AgentKindView,
    pub body: BodyView,
    pub prediction: PredictionView,
}

/// The goal region: a box centred on the goal pose, aligned with its heading, m and rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalView {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub width_m: f64,
    pub length_m: f64,
}

/// A scenario's scene: the road, the bodies and the goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneView {
    pub scenario: String,
    pub road: RoadGeometryView,
    pub ego: BodyView,
    /// Every agent, in the scenario's order (the steps' `agents` follow it).
    pub agents: Vec<SceneAgentView>,
    pub goal: GoalView,
}

impl From<&Scenario> for SceneView {
    fn from(s: &Scenario) -> SceneView {
        SceneView {
            scenario: s.scenario.name.clone(),
            road: road_geometry(&s.road()),
            ego: BodyView {
                width_m: s.ego.vehicle.width_m,
                length_m: s.ego.vehicle.length_m,
                centre_ahead_m: s.ego.vehicle.body_centre_ahead_of_rear_axle_m,
            },
            agents: s
                .agents()
                .iter()
                .map(|a| SceneAgentView {
                    id: a.id.clone(),
                    kind: a.kind.into(),
                    body: BodyView {
                        width_m: a.width_m,
                        length_m: a.length_m,
                        centre_ahead_m: a.length_m / 2.0,
                    },
                    prediction: PredictionView::of(a),
                })
                .collect(),
            goal: GoalView {
                x_m: s.goal.x_m,
                y_m: s.goal.y_m,
                heading_rad: s.goal.heading_deg.to_radians(),
                width_m: s.goal.region_width_m,
                length_m: s.goal.region_length_m,
            },
        }
    }
}

/// A run's scene, as the service serves it: the scene of its stored scenario (overrides
/// applied) and what the run was started with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSceneView {
    pub run: u64,
    /// The scenario file was empty (or only comments): every key has its default.
    pub scenario_builtin: bool,
    /// The names of the stakeholder files the run was started with (the embedded ones' names
    /// when none was sent).
    pub stakeholder_files: Vec<String>,
    #[serde(flatten)]
    pub scene: SceneView,
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_sim::road::RoadSettings;

    #[test]
    fn the_papers_road_is_two_lanes_two_pavements_and_its_lines() {
        let g = road_geometry(&Road::new(RoadSettings::default()));
        let kinds: Vec<(SurfaceKind, Option<i32>)> =
            g.surfaces.iter().map(|s| (s.kind, s.lane)).collect();
        assert_eq!(
            kinds,
            [
                (SurfaceKind::Pavement, None),
                (SurfaceKind::Pavement, None),
                (SurfaceKind::Lane, Some(1)),
                (SurfaceKind::Lane, Some(-1)),
            ]
        );
        // The ego's lane: x from 0 to 4 m, heading +y; drawn 20 m past both ends (y -22..22).
        let own = &g.surfaces[2];
        assert_eq!(
            own.polygon,
            [[0.0, -42.0], [4.0, -42.0], [4.0, 42.0], [0.0, 42.0]]
        );
        assert_eq!(own.direction_rad, Some(std::f64::consts::FRAC_PI_2));
        assert_eq!(
            g.surfaces[3].direction_rad,
            Some(-std::f64::consts::FRAC_PI_2)
        );
        let marks: Vec<MarkingKind> = g.markings.iter().map(|m| m.kind).collect();
        assert_eq!(
            marks,
            [
                MarkingKind::CentreLine,
                MarkingKind::Edge,
                MarkingKind::Edge,
                MarkingKind::RoadEnd,
                MarkingKind::RoadEnd
            ]
        );
        assert_eq!(g.markings[0].line, [[0.0, -42.0], [0.0, 42.0]]);
        assert_eq!(g.markings[3].line, [[-7.0, -22.0], [7.0, -22.0]]);
        assert_eq!(
            g.bounds,
            BoundsView {
                min_x_m: -7.0,
                min_y_m: -42.0,
                max_x_m: 7.0,
                max_y_m: 42.0
            }
        );
    }

    #[test]
    fn two_lanes_each_way_have_dashed_lines_between_them() {
        let g = road_geometry(&Road::new(RoadSettings {
            lanes_each_way: 2,
            lane_width_m: 3.5,
            pavement_width_m: 0.0,
            ..RoadSettings::default()
        }));
        assert_eq!(g.surfaces.len(), 4, "four lanes, no pavement");
        let dashed: Vec<f64> = g
            .markings
            .iter()
            .filter(|m| m.kind == MarkingKind::LaneLine)
            .map(|m| {
                assert_eq!(m.style, LineStyle::Dashed);
                m.line[0][0]
            })
            .collect();
        assert_eq!(dashed, [-3.5, 3.5]);
        assert_eq!((g.bounds.min_x_m, g.bounds.max_x_m), (-7.0, 7.0));
    }

    #[test]
    fn a_scene_reads_back_as_it_was_written() {
        let scenario = Scenario::parse(
            "s.toml",
            "[[agents]]\nid = \"p1\"\nkind = \"pedestrian\"\nx_m = 5.0\ny_m = 5.0\n\
             heading_deg = 180.0\nmotion = \"route\"\nroute = [{ x_m = 5.0, y_m = 5.0, t_s = 2.0 }, \
             { x_m = -5.5, y_m = 5.0, speed_kmh = 5.0 }]\n",
        )
        .expect("the scenario parses");
        let scene = SceneView::from(&scenario);
        let p = &scene.agents[0].prediction;
        assert_eq!(p.model, PredictionModel::Route);
        // From its start at 0 s, the wait's end at 2 s, across at 5 km/h (10.5 m in 7.56 s).
        assert_eq!(p.route.len(), 3, "{p:?}");
        assert_eq!((p.route[1].t_s, p.route[1].x_m), (2.0, 5.0));
        assert!(
            (p.route[2].t_s - (2.0 + 10.5 / (5.0 / 3.6))).abs() < 1e-9,
            "{p:?}"
        );
        assert_eq!(p.horizon_s, 7.0);
        let run = RunSceneView {
            run: 3,
            scenario_builtin: false,
            stakeholder_files: vec!["a.reasons".to_owned()],
            scene,
        };
        let json = serde_json::to_string(&run).expect("a scene serializes");
        let back: RunSceneView = serde_json::from_str(&json).expect("and reads back");
        assert_eq!(back, run);
        assert!(json.contains("\"prediction\":{\"model\":"), "{json}");
    }
}
