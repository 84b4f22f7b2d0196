//! The ego vehicle's geometry: wheelbase, body box and collision circles, relative to its rear
//! axle. One definition, validated once: the simulated vehicle owns it and the planner borrows
//! it, so that the body the planner plans with is the body the simulator moves and measures.
//! The defaults are the paper's ego (docs/paper.md).

use serde::{Deserialize, Serialize};

use crate::geom::{Aabb, Point, Pose};
use crate::settings::{SettingError, Validator};

/// The most collision circles a vehicle may declare (kept small and fixed so that the
/// per-step geometry needs no allocation).
pub const MAX_COLLISION_CIRCLES: usize = 4;

/// Geometry of the ego vehicle. All lengths in metres, measured along the vehicle's
/// longitudinal axis from the rear axle (positive forward). Poses given to its methods are
/// of the modelled reference point, `reference_ahead_of_rear_axle_m` ahead of the rear axle.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleGeometry {
    /// Wheelbase `L`, m. Default 2.86.
    pub wheelbase_m: f64,
    /// `l_r`: how far the modelled reference point lies ahead of the rear axle, m, in
    /// `[0, wheelbase_m]`. Default 0 (rear-axle reference, the paper's experiment).
    pub reference_ahead_of_rear_axle_m: f64,
    /// Body width, m. Default 2.0.
    pub width_m: f64,
    /// Body length, m. Default 3.5.
    pub length_m: f64,
    /// Where the centre of the body box lies ahead of the rear axle, m. Default 1.43.
    pub body_centre_ahead_of_rear_axle_m: f64,
    /// Radius of every collision circle, m. Default 1.414.
    pub collision_circle_radius_m: f64,
    /// Centres of the collision circles ahead of the rear axle, m; 1 to
    /// [`MAX_COLLISION_CIRCLES`] of them. Default `[0.68, 2.18]`.
    pub collision_circle_offsets_m: Vec<f64>,
}

impl Default for VehicleGeometry {
    fn default() -> Self {
        Self {
            wheelbase_m: 2.86,
            reference_ahead_of_rear_axle_m: 0.0,
            width_m: 2.0,
            length_m: 3.5,
            body_centre_ahead_of_rear_axle_m: 1.43,
            collision_circle_radius_m: 1.414,
            collision_circle_offsets_m: vec![0.68, 2.18],
        }
    }
}

/// Collision circles of one vehicle pose: centres in the world frame plus their common
/// radius. A fixed-capacity array so that collision checks allocate nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionCircles {
    centres: [Point; MAX_COLLISION_CIRCLES],
    len: usize,
    pub radius_m: f64,
}

impl CollisionCircles {
    pub fn centres(&self) -> &[Point] {
        &self.centres[..self.len]
    }
}

impl VehicleGeometry {
    /// Every problem, keys relative to this struct (`wheelbase_m`, ...).
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("wheelbase_m", self.wheelbase_m, 0.1, 20.0);
        if self.wheelbase_m.is_finite() && self.wheelbase_m > 0.0 {
            v.check_range(
                "reference_ahead_of_rear_axle_m",
                self.reference_ahead_of_rear_axle_m,
                0.0,
                self.wheelbase_m,
            );
        }
        v.check_positive("width_m", self.width_m);
        v.check_positive("length_m", self.length_m);
        v.check_range(
            "body_centre_ahead_of_rear_axle_m",
            self.body_centre_ahead_of_rear_axle_m,
            -50.0,
            50.0,
        );
        v.check_positive("collision_circle_radius_m", self.collision_circle_radius_m);
        v.check_count(
            "collision_circle_offsets_m",
            self.collision_circle_offsets_m.len(),
            1,
            MAX_COLLISION_CIRCLES,
        );
        for (i, offset) in self.collision_circle_offsets_m.iter().enumerate() {
            v.check_range(
                &format!("collision_circle_offsets_m[{i}]"),
                *offset,
                -50.0,
                50.0,
            );
        }
        v.finish()
    }

    /// The collision circles at `pose` (world-frame centres, common radius).
    pub fn collision_circles(&self, pose: &Pose) -> CollisionCircles {
        let (sin, cos) = pose.heading_rad.sin_cos();
        self.collision_circles_with(pose.x_m, pose.y_m, cos, sin)
    }

    /// [`Self::collision_circles`] with the heading's cosine and sine already known (the
    /// planner's hot path).
    pub fn collision_circles_with(
        &self,
        x_m: f64,
        y_m: f64,
        cos: f64,
        sin: f64,
    ) -> CollisionCircles {
        let rear = vehicle_to_world(
            x_m,
            y_m,
            cos,
            sin,
            -self.reference_ahead_of_rear_axle_m,
            0.0,
        );
        let mut centres = [Point::origin(); MAX_COLLISION_CIRCLES];
        let len = self
            .collision_circle_offsets_m
            .len()
            .min(MAX_COLLISION_CIRCLES);
        for (c, offset) in centres.iter_mut().zip(&self.collision_circle_offsets_m) {
            *c = vehicle_to_world(rear.x, rear.y, cos, sin, *offset, 0.0);
        }
        CollisionCircles {
            centres,
            len,
            radius_m: self.collision_circle_radius_m,
        }
    }

    /// The body box's corners at `pose`, world frame, counter-clockwise starting at the rear
    /// right: rear-right, front-right, front-left, rear-left.
    pub fn body_corners(&self, pose: &Pose) -> [Point; 4] {
        let (sin, cos) = pose.heading_rad.sin_cos();
        self.body_corners_with(pose.x_m, pose.y_m, cos, sin)
    }

    /// [`Self::body_corners`] with the heading's cosine and sine already known (the planner's
    /// hot path).
    pub fn body_corners_with(&self, x_m: f64, y_m: f64, cos: f64, sin: f64) -> [Point; 4] {
        let rear = vehicle_to_world(
            x_m,
            y_m,
            cos,
            sin,
            -self.reference_ahead_of_rear_axle_m,
            0.0,
        );
        let at = |forward_m, left_m| vehicle_to_world(rear.x, rear.y, cos, sin, forward_m, left_m);
        let c = self.body_centre_ahead_of_rear_axle_m;
        let half_l = self.length_m / 2.0;
        let half_w = self.width_m / 2.0;
        [
            at(c - half_l, -half_w),
            at(c + half_l, -half_w),
            at(c + half_l, half_w),
            at(c - half_l, half_w),
        ]
    }

    /// How deep the body reaches into `region`, metres: the overlap area of the body box and
    /// the region divided by the body's length. For a body aligned with a lane this is exactly
    /// how far its side has crossed the lane's edge (so it matches the policymaker's lateral
    /// displacement); it grows monotonically up to the body width once the body is fully
    /// inside, whatever the body's heading. 0 when they do not overlap.
    pub fn intrusion_depth_m(&self, pose: &Pose, region: &Aabb) -> f64 {
        overlap_area_m2(&self.body_corners(pose), region) / self.length_m
    }
}

/// The world position of the point `forward_m` ahead of and `left_m` to the left of
/// `(x_m, y_m)` on a heading of cosine `cos` and sine `sin`: the arithmetic of
/// [`Pose::pos_in_world`], with the trigonometry done once by the caller.
fn vehicle_to_world(x_m: f64, y_m: f64, cos: f64, sin: f64, forward_m: f64, left_m: f64) -> Point {
    Point::new(
        x_m + cos * forward_m - sin * left_m,
        y_m + sin * forward_m + cos * left_m,
    )
}

/// Area of the intersection of a convex quadrilateral (counter-clockwise) and a box, m², by
/// clipping the polygon against the box's four sides (Sutherland–Hodgman). Fixed-size
/// buffers: each clip adds at most one vertex, so 8 suffice.
pub fn overlap_area_m2(quad: &[Point; 4], region: &Aabb) -> f64 {
    // Quick rejection on bounding boxes: the common case (body far from the region).
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (quad[0].x, quad[0].x, quad[0].y, quad[0].y);
    for p in &quad[1..] {
        min_x = min_x.min(p.x);
        max_x = max_x.max(p.x);
        min_y = min_y.min(p.y);
        max_y = max_y.max(p.y);
    }
    if max_x <= region.min_x_m
        || min_x >= region.max_x_m
        || max_y <= region.min_y_m
        || min_y >= region.max_y_m
    {
        return 0.0;
    }
    let mut a = [Point::origin(); 8];
    let mut b = [Point::origin(); 8];
    a[..4].copy_from_slice(quad);
    let mut n = 4;
    // Each side: (axis 0 = x / 1 = y, bound, keep the side where coordinate >= bound when
    // `keep_above`).
    let sides = [
        (0usize, region.min_x_m, true),
        (0usize, region.max_x_m, false),
        (1usize, region.min_y_m, true),
        (1usize, region.max_y_m, false),
    ];
    for (axis, bound, keep_above) in sides {
        let inside = |p: &Point| {
            let c = if axis == 0 { p.x } else { p.y };
            if keep_above { c >= bound } else { c <= bound }
        };
        let mut m = 0;
        for i in 0..n {
            let cur = a[i];
            let next = a[(i + 1) % n];
            let (cur_in, next_in) = (inside(&cur), inside(&next));
            if cur_in {
                b[m] = cur;
                m += 1;
            }
            if cur_in != next_in {
                let (c0, c1) = if axis == 0 {
                    (cur.x, next.x)
                } else {
                    (cur.y, next.y)
                };
                let t = (bound - c0) / (c1 - c0);
                b[m] = cur + (next - cur) * t;
                m += 1;
            }
        }
        n = m;
        a[..n].copy_from_slice(&b[..n]);
        if n < 3 {
            return 0.0;
        }
    }
    // Shoelace formula.
    let mut twice_area = 0.0;
    for i in 0..n {
        let p = a[i];
        let q = a[(i + 1) % n];
        twice_area += p.x * q.y - q.x * p.y;
    }
    0.5 * twice_area.abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn oncoming_lane() -> Aabb {
        Aabb {
            min_x_m: -4.0,
            max_x_m: 0.0,
            min_y_m: -30.0,
            max_y_m: 30.0,
        }
    }

    #[test]
    fn default_geometry_is_valid_and_bad_geometry_reports_keys() {
        assert_eq!(VehicleGeometry::default().validate(), Ok(()));
        let bad = VehicleGeometry {
            wheelbase_m: 0.0,
            collision_circle_offsets_m: vec![],
            width_m: f64::NAN,
            ..VehicleGeometry::default()
        };
        let keys: Vec<String> = bad
            .validate()
            .expect_err("invalid")
            .into_iter()
            .map(|e| e.key)
            .collect();
        assert_eq!(
            keys,
            ["wheelbase_m", "width_m", "collision_circle_offsets_m"]
        );
    }

    #[test]
    fn body_corners_of_the_start_pose() {
        let geometry = VehicleGeometry::default();
        let corners = geometry.body_corners(&Pose::new(2.0, -22.0, FRAC_PI_2));
        // Heading +y: rear right = (3, -22 + 1.43 - 1.75), front left = (1, -22 + 1.43 + 1.75).
        assert!((corners[0] - Point::new(3.0, -22.32)).norm() < 1e-12);
        assert!((corners[2] - Point::new(1.0, -18.82)).norm() < 1e-12);
    }

    #[test]
    fn the_shape_follows_the_rear_axle() {
        let geometry = VehicleGeometry::default();
        let pose = Pose::new(2.0, -22.0, FRAC_PI_2);
        let circles = geometry.collision_circles(&pose);
        assert_eq!(circles.radius_m, 1.414);
        let c = circles.centres();
        assert_eq!(c.len(), 2);
        assert!((c[0] - Point::new(2.0, -21.32)).norm() < 1e-12);
        assert!((c[1] - Point::new(2.0, -19.82)).norm() < 1e-12);
        // Body 2.0 x 3.5 centred 1.43 ahead: y from -22.32 to -18.82, x from 1 to 3.
        let corners = geometry.body_corners(&pose);
        let expect = [(3.0, -22.32), (3.0, -18.82), (1.0, -18.82), (1.0, -22.32)];
        for (p, (x, y)) in corners.iter().zip(expect) {
            assert!((p.x - x).abs() < 1e-12 && (p.y - y).abs() < 1e-12, "{p}");
        }
        // With l_r > 0 the shape stays attached to the rear axle.
        let shifted = VehicleGeometry {
            reference_ahead_of_rear_axle_m: 1.0,
            ..VehicleGeometry::default()
        };
        let ahead = Pose::new(2.0, -21.0, FRAC_PI_2);
        assert!((shifted.collision_circles(&ahead).centres()[0] - c[0]).norm() < 1e-12);
        assert!((shifted.body_corners(&ahead)[2] - corners[2]).norm() < 1e-12);
        let too_far = VehicleGeometry {
            reference_ahead_of_rear_axle_m: 3.0,
            ..VehicleGeometry::default()
        };
        let errors = too_far.validate().expect_err("l_r beyond the wheelbase");
        assert_eq!(errors[0].key, "reference_ahead_of_rear_axle_m");
    }

    #[test]
    fn intrusion_depth_is_the_lateral_crossing_for_an_aligned_body() {
        let geometry = VehicleGeometry::default();
        let lane = oncoming_lane();
        // Rear axle at x = 2: left edge at x = 1, no intrusion.
        assert_eq!(
            geometry.intrusion_depth_m(&Pose::new(2.0, 0.0, FRAC_PI_2), &lane),
            0.0
        );
        // Left edge touching the centre line: no intrusion.
        assert!(geometry.intrusion_depth_m(&Pose::new(1.0, 0.0, FRAC_PI_2), &lane) < 1e-12);
        // Left edge 0.6 m over the centre line.
        let d = geometry.intrusion_depth_m(&Pose::new(0.4, 0.0, FRAC_PI_2), &lane);
        assert!((d - 0.6).abs() < 1e-12, "{d}");
        // Fully inside: the body width, also when driving the other way.
        let d = geometry.intrusion_depth_m(&Pose::new(-2.0, 0.0, -FRAC_PI_2), &lane);
        assert!((d - 2.0).abs() < 1e-12, "{d}");
    }

    #[test]
    fn overlap_area_of_a_rotated_square_matches_geometry() {
        // A unit square rotated 45° about the origin, half of it in x <= 0: area 0.5.
        let h = 0.5_f64.sqrt();
        let diamond = [
            Point::new(0.0, -h),
            Point::new(h, 0.0),
            Point::new(0.0, h),
            Point::new(-h, 0.0),
        ];
        let half = Aabb {
            min_x_m: -5.0,
            max_x_m: 0.0,
            min_y_m: -5.0,
            max_y_m: 5.0,
        };
        assert!((overlap_area_m2(&diamond, &half) - 0.5).abs() < 1e-12);
        // The corner x >= 0, y >= 0 is a right triangle with legs h: area h²/2 = 0.25.
        let quadrant = Aabb {
            min_x_m: 0.0,
            max_x_m: 5.0,
            min_y_m: 0.0,
            max_y_m: 5.0,
        };
        assert!((overlap_area_m2(&diamond, &quadrant) - 0.25).abs() < 1e-12);
        let far = Aabb {
            min_x_m: 3.0,
            max_x_m: 5.0,
            min_y_m: 3.0,
            max_y_m: 5.0,
        };
        assert_eq!(overlap_area_m2(&diamond, &far), 0.0);
    }
}
