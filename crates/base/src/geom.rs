//! Geometry shared by every layer: nalgebra aliases, poses, angles and frames.
//!
//! World frame (the paper's): `x` is lateral, `y` is longitudinal, the road's centre line is
//! `x = 0` and the ego's own lane is `x > 0`. A heading of π/2 points along +y.

use nalgebra::{Isometry2, Point2, Vector2};
use serde::{Deserialize, Serialize};

/// A position or displacement in metres.
pub type Vec2 = Vector2<f64>;
/// A point in the world frame, metres.
pub type Point = Point2<f64>;

/// A planar pose: position of the reference point (metres) and heading (radians, world frame,
/// counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
}

impl Pose {
    pub const fn new(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            heading_rad,
        }
    }

    pub fn position(&self) -> Point {
        Point::new(self.x_m, self.y_m)
    }

    /// Unit vector along the heading.
    pub fn forward(&self) -> Vec2 {
        Vec2::new(self.heading_rad.cos(), self.heading_rad.sin())
    }

    /// Unit vector to the left of the heading.
    pub fn left(&self) -> Vec2 {
        Vec2::new(-self.heading_rad.sin(), self.heading_rad.cos())
    }

    /// The transform taking vehicle-frame coordinates (x forward, y left, origin at the
    /// reference point) to world coordinates.
    pub fn world_from_vehicle(&self) -> Isometry2<f64> {
        Isometry2::new(Vec2::new(self.x_m, self.y_m), self.heading_rad)
    }

    /// World position of a point given in the vehicle frame (`forward_m` ahead, `left_m` to
    /// the left of the reference point).
    pub fn pos_in_world(&self, forward_m: f64, left_m: f64) -> Point {
        self.position() + self.forward() * forward_m + self.left() * left_m
    }
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut a = angle_rad.rem_euclid(TAU);
    if a > PI {
        a -= TAU;
    }
    a
}

/// The signed smallest difference `to - from`, in (-π, π].
pub fn angle_diff(to_rad: f64, from_rad: f64) -> f64 {
    wrap_angle(to_rad - from_rad)
}

/// Kilometres per hour to metres per second.
pub fn kmh_to_mps(speed_kmh: f64) -> f64 {
    speed_kmh / 3.6
}

/// An axis-aligned box in the world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    pub min_x_m: f64,
    pub max_x_m: f64,
    pub min_y_m: f64,
    pub max_y_m: f64,
}

impl Aabb {
    pub fn contains(&self, p: Point) -> bool {
        p.x >= self.min_x_m && p.x <= self.max_x_m && p.y >= self.min_y_m && p.y <= self.max_y_m
    }

    /// Euclidean distance from `p` to the box (0 inside).
    pub fn distance_to(&self, p: Point) -> f64 {
        let dx = (self.min_x_m - p.x).max(0.0).max(p.x - self.max_x_m);
        let dy = (self.min_y_m - p.y).max(0.0).max(p.y - self.max_y_m);
        dx.hypot(dy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.25) - 0.25).abs() < 1e-15);
        assert!((angle_diff(0.1, 2.0 * PI - 0.1) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn vehicle_frame_maps_forward_to_heading() {
        let pose = Pose::new(2.0, -22.0, FRAC_PI_2);
        let front = pose.pos_in_world(1.43, 0.0);
        assert!((front.x - 2.0).abs() < 1e-12 && (front.y + 20.57).abs() < 1e-12);
        // The left of a vehicle heading +y is -x (towards the centre line).
        let left = pose.pos_in_world(0.0, 1.0);
        assert!((left.x - 1.0).abs() < 1e-12);
        let iso = pose.world_from_vehicle() * Point::new(1.43, 0.0);
        assert!((iso - front).norm() < 1e-12);
    }

    #[test]
    fn aabb_distance() {
        let b = Aabb {
            min_x_m: 0.0,
            max_x_m: 1.0,
            min_y_m: 0.0,
            max_y_m: 1.0,
        };
        assert_eq!(b.distance_to(Point::new(0.5, 0.5)), 0.0);
        assert!((b.distance_to(Point::new(4.0, 5.0)) - 5.0).abs() < 1e-12);
    }
}

/// Whether two convex polygons (corners in order, either winding) overlap, by the separating
/// axis theorem. Touching counts as overlap.
pub fn convex_polygons_overlap(a: &[Point], b: &[Point]) -> bool {
    fn separated_along_edges_of(p: &[Point], a: &[Point], b: &[Point]) -> bool {
        (0..p.len()).any(|i| {
            let edge = p[(i + 1) % p.len()] - p[i];
            let axis = Vec2::new(-edge.y, edge.x);
            let project = |poly: &[Point]| {
                poly.iter()
                    .map(|q| axis.dot(&q.coords))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let (a_lo, a_hi) = project(a);
            let (b_lo, b_hi) = project(b);
            a_hi < b_lo || b_hi < a_lo
        })
    }
    !(separated_along_edges_of(a, a, b) || separated_along_edges_of(b, a, b))
}

/// Distance from a point to a convex polygon (0 inside), m.
pub fn distance_to_convex_polygon(p: Point, poly: &[Point]) -> f64 {
    let n = poly.len();
    let mut inside = true;
    let mut sign = 0.0;
    let mut best = f64::INFINITY;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let ab = b - a;
        let ap = p - a;
        let cross = ab.x * ap.y - ab.y * ap.x;
        if cross != 0.0 {
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                inside = false;
            }
        }
        let t = (ap.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        best = best.min((a + ab * t - p).norm());
    }
    if inside { 0.0 } else { best }
}

/// The least distance between two convex polygons, m (0 when they touch or overlap): a
/// clearance between bodies.
pub fn convex_polygons_distance(a: &[Point], b: &[Point]) -> f64 {
    if convex_polygons_overlap(a, b) {
        return 0.0;
    }
    // Disjoint convex polygons are closest at a vertex of one and an edge of the other.
    let one_way = |p: &[Point], q: &[Point]| {
        p.iter()
            .map(|&c| distance_to_convex_polygon(c, q))
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, b).min(one_way(b, a))
}

/// When two convex polygons moving at constant velocities first touch, s from now: 0 when
/// they already do, `None` when they do not within `horizon_s`. Exact: by the separating
/// axis theorem each edge normal gives the interval of time over which the projections
/// overlap, and the polygons touch when all do.
pub fn time_to_contact(
    a: &[Point],
    a_velocity_mps: Vec2,
    b: &[Point],
    b_velocity_mps: Vec2,
    horizon_s: f64,
) -> Option<f64> {
    let w = b_velocity_mps - a_velocity_mps;
    let (mut enter, mut exit) = (0.0_f64, horizon_s);
    let normals = |p: &[Point]| {
        (0..p.len())
            .map(|i| {
                let e = p[(i + 1) % p.len()] - p[i];
                Vec2::new(-e.y, e.x)
            })
            .collect::<Vec<_>>()
    };
    for n in normals(a).into_iter().chain(normals(b)) {
        if n.norm_squared() == 0.0 {
            continue;
        }
        let project = |poly: &[Point]| {
            poly.iter()
                .map(|q| n.dot(&q.coords))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                })
        };
        let (a_lo, a_hi) = project(a);
        let (b_lo, b_hi) = project(b);
        let speed = w.dot(&n);
        if speed == 0.0 {
            if b_hi < a_lo || b_lo > a_hi {
                return None;
            }
            continue;
        }
        // b's interval moves by `speed · t`: overlapping while a_lo - b_hi <= speed t <= a_hi - b_lo.
        let (t0, t1) = ((a_lo - b_hi) / speed, (a_hi - b_lo) / speed);
        let (t0, t1) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        enter = enter.max(t0);
        exit = exit.min(t1);
        if enter > exit {
            return None;
        }
    }
    Some(enter)
}

#[cfg(test)]
mod polygon_tests {
    use super::*;

    fn square(cx: f64, cy: f64, half: f64) -> [Point; 4] {
        [
            Point::new(cx - half, cy - half),
            Point::new(cx + half, cy - half),
            Point::new(cx + half, cy + half),
            Point::new(cx - half, cy + half),
        ]
    }

    #[test]
    fn overlap_by_separating_axes() {
        assert!(convex_polygons_overlap(
            &square(0.0, 0.0, 1.0),
            &square(1.5, 0.0, 1.0)
        ));
        assert!(!convex_polygons_overlap(
            &square(0.0, 0.0, 1.0),
            &square(2.5, 0.0, 1.0)
        ));
        // A diamond whose corner points into the square's corner gap: separated along its own
        // edge normal only.
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let diamond = [
            Point::new(2.0 + 1.2, 2.0),
            Point::new(2.0, 2.0 + 1.2),
            Point::new(2.0 - 1.2 * r * r * 2.0, 2.0),
            Point::new(2.0, 2.0 - 1.2),
        ];
        assert!(!convex_polygons_overlap(&square(0.0, 0.0, 1.0), &diamond));
    }

    #[test]
    fn polygon_distance_and_time_to_contact() {
        let a = square(0.0, 0.0, 1.0);
        let b = square(5.0, 0.0, 1.0);
        // 3 m between the facing edges.
        assert!((convex_polygons_distance(&a, &b) - 3.0).abs() < 1e-12);
        assert_eq!(convex_polygons_distance(&a, &square(1.5, 0.0, 1.0)), 0.0);
        // Diagonal: corner (1, 1) to corner (4, 4): 3·√2.
        let c = square(5.0, 5.0, 1.0);
        assert!((convex_polygons_distance(&a, &c) - 18f64.sqrt()).abs() < 1e-12);
        // Closing at 2 m/s: 3 m in 1.5 s; at rest: never; moving apart: never.
        let still = Vec2::zeros();
        let ttc = time_to_contact(&a, still, &b, Vec2::new(-2.0, 0.0), 10.0);
        assert!((ttc.expect("they meet") - 1.5).abs() < 1e-12);
        assert_eq!(time_to_contact(&a, still, &b, still, 10.0), None);
        assert_eq!(
            time_to_contact(&a, still, &b, Vec2::new(1.0, 0.0), 10.0),
            None
        );
        // Passing beside with 1 m to spare: never touches.
        let beside = square(5.0, 3.0, 1.0);
        assert_eq!(
            time_to_contact(&a, still, &beside, Vec2::new(-2.0, 0.0), 10.0),
            None
        );
        // Beyond the horizon: not within it.
        assert_eq!(
            time_to_contact(&a, still, &b, Vec2::new(-0.1, 0.0), 10.0),
            None
        );
        // Overlapping now: 0.
        assert_eq!(
            time_to_contact(&a, still, &square(1.0, 0.0, 1.0), still, 10.0),
            Some(0.0)
        );
    }

    #[test]
    fn point_polygon_distance() {
        let sq = square(0.0, 0.0, 1.0);
        assert_eq!(distance_to_convex_polygon(Point::new(0.2, -0.3), &sq), 0.0);
        assert!((distance_to_convex_polygon(Point::new(3.0, 0.0), &sq) - 2.0).abs() < 1e-12);
        let d = distance_to_convex_polygon(Point::new(2.0, 2.0), &sq);
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
    }
}
