//! The few vehicle numbers the planner needs: wheelbase (for the primitives' curvature), the
//! collision circles and the body box (for the traffic-rule intrusion). The planner takes them
//! as its own input so that it does not depend on `sim`.

use serde::{Deserialize, Serialize};

use crate::geom::{Aabb, Point, Pose};
use crate::settings::{SettingError, Validator};

/// The ego's geometry relative to its reference point, the rear axle. Defaults: the paper's
/// ego (reference-facts.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleShape {
    /// Distance between the axles, metres. Default 2.86.
    pub wheelbase_m: f64,
    /// Centres of the collision circles, metres ahead of the rear axle on the vehicle's
    /// centre line. Default `[0.68, 2.18]`.
    pub circle_offsets_m: Vec<f64>,
    /// Radius of every collision circle, metres; obstacles are inflated by it. Default 1.414.
    pub circle_radius_m: f64,
    /// Body box width, metres. Default 2.0.
    pub body_width_m: f64,
    /// Body box length, metres. Default 3.5.
    pub body_length_m: f64,
    /// Distance of the body box's centre ahead of the rear axle, metres. Default 1.43.
    pub body_centre_ahead_m: f64,
}

impl Default for VehicleShape {
    fn default() -> Self {
        Self {
            wheelbase_m: 2.86,
            circle_offsets_m: vec![0.68, 2.18],
            circle_radius_m: 1.414,
            body_width_m: 2.0,
            body_length_m: 3.5,
            body_centre_ahead_m: 1.43,
        }
    }
}

impl VehicleShape {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("wheelbase_m", self.wheelbase_m, 0.1, 20.0);
        v.check_count("circle_offsets_m", self.circle_offsets_m.len(), 1, 16);
        for (i, offset) in self.circle_offsets_m.iter().enumerate() {
            v.check_range(&format!("circle_offsets_m[{i}]"), *offset, -20.0, 20.0);
        }
        v.check_range("circle_radius_m", self.circle_radius_m, 0.01, 10.0);
        v.check_range("body_width_m", self.body_width_m, 0.1, 10.0);
        v.check_range("body_length_m", self.body_length_m, 0.1, 30.0);
        v.check_range("body_centre_ahead_m", self.body_centre_ahead_m, -20.0, 20.0);
        v.finish()
    }

    /// The body box's corners in the world, counter-clockwise (rear right, front right, front
    /// left, rear left).
    pub fn body_corners(&self, pose: &Pose) -> [Point; 4] {
        let (sin, cos) = pose.heading_rad.sin_cos();
        self.body_corners_with(pose.x_m, pose.y_m, cos, sin)
    }

    /// [`Self::body_corners`] with the heading's cosine and sine already known.
    pub(crate) fn body_corners_with(&self, x_m: f64, y_m: f64, cos: f64, sin: f64) -> [Point; 4] {
        let centre_x = x_m + cos * self.body_centre_ahead_m;
        let centre_y = y_m + sin * self.body_centre_ahead_m;
        let half_l = 0.5 * self.body_length_m;
        let half_w = 0.5 * self.body_width_m;
        // forward = (cos, sin), left = (-sin, cos).
        let corner = |fwd: f64, left: f64| {
            Point::new(
                centre_x + cos * fwd - sin * left,
                centre_y + sin * fwd + cos * left,
            )
        };
        [
            corner(-half_l, -half_w),
            corner(half_l, -half_w),
            corner(half_l, half_w),
            corner(-half_l, half_w),
        ]
    }

    /// How deep the body reaches into `region`, metres: the overlap area of the body box and
    /// the region divided by the body's length. For a body aligned with a lane this is exactly
    /// how far its side has crossed the lane's edge (so it matches the policymaker's lateral
    /// displacement); it grows monotonically up to the body width once the body is fully
    /// inside, whatever the body's heading. 0 when they do not overlap.
    pub fn intrusion_depth_m(&self, pose: &Pose, region: &Aabb) -> f64 {
        let corners = self.body_corners(pose);
        overlap_area_m2(&corners, region) / self.body_length_m
    }
}

/// Area of the intersection of a convex quadrilateral (counter-clockwise) and a box, m², by
/// clipping the polygon against the box's four sides (Sutherland–Hodgman). Fixed-size
/// buffers: each clip adds at most one vertex, so 8 suffice.
pub(crate) fn overlap_area_m2(quad: &[Point; 4], region: &Aabb) -> f64 {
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
    fn default_shape_is_valid_and_bad_shape_reports_keys() {
        assert_eq!(VehicleShape::default().validate(), Ok(()));
        let bad = VehicleShape {
            wheelbase_m: 0.0,
            circle_offsets_m: vec![],
            body_width_m: f64::NAN,
            ..VehicleShape::default()
        };
        let keys: Vec<String> = bad
            .validate()
            .expect_err("invalid")
            .into_iter()
            .map(|e| e.key)
            .collect();
        assert_eq!(keys, ["wheelbase_m", "circle_offsets_m", "body_width_m"]);
    }

    #[test]
    fn body_corners_of_the_start_pose() {
        let shape = VehicleShape::default();
        let corners = shape.body_corners(&Pose::new(2.0, -22.0, FRAC_PI_2));
        // Heading +y: rear right = (3, -22 + 1.43 - 1.75), front left = (1, -22 + 1.43 + 1.75).
        assert!((corners[0] - Point::new(3.0, -22.32)).norm() < 1e-12);
        assert!((corners[2] - Point::new(1.0, -18.82)).norm() < 1e-12);
    }

    #[test]
    fn intrusion_depth_is_the_lateral_crossing_for_an_aligned_body() {
        let shape = VehicleShape::default();
        let lane = oncoming_lane();
        // Rear axle at x = 2: left edge at x = 1, no intrusion.
        assert_eq!(
            shape.intrusion_depth_m(&Pose::new(2.0, 0.0, FRAC_PI_2), &lane),
            0.0
        );
        // Left edge touching the centre line: no intrusion.
        assert!(shape.intrusion_depth_m(&Pose::new(1.0, 0.0, FRAC_PI_2), &lane) < 1e-12);
        // Left edge 0.6 m over the centre line.
        let d = shape.intrusion_depth_m(&Pose::new(0.4, 0.0, FRAC_PI_2), &lane);
        assert!((d - 0.6).abs() < 1e-12, "{d}");
        // Fully inside: the body width, also when driving the other way.
        let d = shape.intrusion_depth_m(&Pose::new(-2.0, 0.0, -FRAC_PI_2), &lane);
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
