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
