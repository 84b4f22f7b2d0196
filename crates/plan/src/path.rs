//! The planner's output: a densely sampled reference path for the tracker, with arc length,
//! heading and curvature at every point, interpolation and projection.

use reasonable_base::geom::{Point, Pose, Vec2, angle_diff, wrap_angle};

/// One point of a path: the rear axle's position and heading, arc length from the path's
/// start, and the curvature of the path just after the point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub s_m: f64,
    pub curvature_per_m: f64,
}

impl PathPoint {
    pub fn position(&self) -> Point {
        Point::new(self.x_m, self.y_m)
    }
}

/// A constant-curvature piece of a path (one motion primitive, or a straight line).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSegment {
    /// The primitive's steering angle, radians (0 for a straight line).
    pub steering_rad: f64,
    pub curvature_per_m: f64,
    pub start_s_m: f64,
    pub length_m: f64,
}

/// Where a point projects onto a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest point of the path, metres.
    pub s_m: f64,
    /// Signed distance from the path to the point, metres, positive to the path's left.
    pub lateral_error_m: f64,
    /// Unsigned distance to the nearest point of the path, metres (differs from
    /// `|lateral_error_m|` only beyond the path's ends).
    pub distance_m: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("a straight path needs two distinct, finite end points")]
    DegenerateStraight,
    #[error("path spacing {0} m must be finite and > 0")]
    BadSpacing(f64),
}

/// How far behind the hint [`Path::project`] looks, metres.
const PROJECT_BEHIND_M: f64 = 2.0;
/// How far ahead of the hint [`Path::project`] looks, metres: far more than the ego moves in
/// one control step (30 km/h x 0.1 s = 0.83 m).
const PROJECT_AHEAD_M: f64 = 10.0;

/// A reference path: at least one point, arc length strictly increasing from 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    points: Vec<PathPoint>,
    segments: Vec<PathSegment>,
}

impl Path {
    /// Built by the planner from consistent samples (non-empty, increasing s).
    pub(crate) fn from_parts(points: Vec<PathPoint>, segments: Vec<PathSegment>) -> Self {
        Self { points, segments }
    }

    /// A path of one point (the fallback of last resort: hold still).
    pub fn stationary(at: Point) -> Self {
        Self::from_parts(
            vec![PathPoint {
                x_m: at.x,
                y_m: at.y,
                heading_rad: 0.0,
                s_m: 0.0,
                curvature_per_m: 0.0,
            }],
            Vec::new(),
        )
    }

    /// This path continued straight along its final heading to `target`'s projection on that
    /// line, with points `spacing_m` apart at most (no kink; a target ahead on the final
    /// heading is reached exactly). Unchanged when the projection is less than half a spacing
    /// ahead.
    pub fn extended_to(self, target: Point, spacing_m: f64) -> Self {
        let end = self.end();
        let forward = Vec2::new(end.heading_rad.cos(), end.heading_rad.sin());
        let extra_m = (target - end.position()).dot(&forward);
        if extra_m <= spacing_m / 2.0 {
            return self;
        }
        let Path {
            mut points,
            mut segments,
        } = self;
        let n = (extra_m / spacing_m).ceil() as usize;
        for i in 1..=n {
            let d = extra_m * i as f64 / n as f64;
            points.push(PathPoint {
                x_m: end.x_m + forward.x * d,
                y_m: end.y_m + forward.y * d,
                heading_rad: end.heading_rad,
                s_m: end.s_m + d,
                curvature_per_m: 0.0,
            });
        }
        if let Some(last) = points.len().checked_sub(n + 1).map(|i| &mut points[i]) {
            last.curvature_per_m = 0.0;
        }
        segments.push(PathSegment {
            steering_rad: 0.0,
            curvature_per_m: 0.0,
            start_s_m: end.s_m,
            length_m: extra_m,
        });
        Self::from_parts(points, segments)
    }

    /// A path of constant-curvature pieces `(curvature_per_m, length_m)` from `start`, with
    /// points at most `spacing_m` apart, on the exact arcs (what the planner's primitives
    /// are; for tests and hand-made paths).
    pub fn from_arcs(start: Pose, arcs: &[(f64, f64)], spacing_m: f64) -> Result<Self, PathError> {
        if !(spacing_m.is_finite() && spacing_m > 0.0) {
            return Err(PathError::BadSpacing(spacing_m));
        }
        let valid = |&(k, l): &(f64, f64)| k.is_finite() && l.is_finite() && l > 0.0;
        if arcs.is_empty() || !arcs.iter().all(valid) {
            return Err(PathError::DegenerateStraight);
        }
        let mut points = vec![PathPoint {
            x_m: start.x_m,
            y_m: start.y_m,
            heading_rad: start.heading_rad,
            s_m: 0.0,
            curvature_per_m: arcs[0].0,
        }];
        let mut segments = Vec::with_capacity(arcs.len());
        for &(k, length_m) in arcs {
            let from = points[points.len() - 1];
            segments.push(PathSegment {
                steering_rad: 0.0,
                curvature_per_m: k,
                start_s_m: from.s_m,
                length_m,
            });
            if let Some(last) = points.last_mut() {
                last.curvature_per_m = k;
            }
            let n = ((length_m / spacing_m).ceil() as usize).max(1);
            for j in 1..=n {
                let d = length_m * j as f64 / n as f64;
                let h = from.heading_rad + k * d;
                let (dx, dy) = if k.abs() < 1e-12 {
                    (d * from.heading_rad.cos(), d * from.heading_rad.sin())
                } else {
                    (
                        (h.sin() - from.heading_rad.sin()) / k,
                        (from.heading_rad.cos() - h.cos()) / k,
                    )
                };
                points.push(PathPoint {
                    x_m: from.x_m + dx,
                    y_m: from.y_m + dy,
                    heading_rad: wrap_angle(h),
                    s_m: from.s_m + d,
                    curvature_per_m: k,
                });
            }
        }
        Ok(Self::from_parts(points, segments))
    }

    /// A straight path from `from` to `to` with points at most `spacing_m` apart.
    pub fn straight(from: Point, to: Point, spacing_m: f64) -> Result<Self, PathError> {
        if !(spacing_m.is_finite() && spacing_m > 0.0) {
            return Err(PathError::BadSpacing(spacing_m));
        }
        let d = to - from;
        let length_m = d.norm();
        if !(length_m.is_finite() && length_m > 0.0 && from.x.is_finite() && from.y.is_finite()) {
            return Err(PathError::DegenerateStraight);
        }
        let n = (length_m / spacing_m).ceil();
        if n > 1.0e7 {
            return Err(PathError::BadSpacing(spacing_m));
        }
        let n = (n as usize).max(1);
        let heading_rad = d.y.atan2(d.x);
        let points = (0..=n)
            .map(|j| {
                let f = j as f64 / n as f64;
                let p = from + d * f;
                PathPoint {
                    x_m: p.x,
                    y_m: p.y,
                    heading_rad,
                    s_m: length_m * f,
                    curvature_per_m: 0.0,
                }
            })
            .collect();
        Ok(Self {
            points,
            segments: vec![PathSegment {
                steering_rad: 0.0,
                curvature_per_m: 0.0,
                start_s_m: 0.0,
                length_m,
            }],
        })
    }

    pub fn points(&self) -> &[PathPoint] {
        &self.points
    }

    /// The constant-curvature pieces (motion primitives) the path is made of, in order.
    pub fn segments(&self) -> &[PathSegment] {
        &self.segments
    }

    pub fn length_m(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.s_m)
    }

    pub fn start(&self) -> PathPoint {
        self.points[0]
    }

    pub fn end(&self) -> PathPoint {
        self.points[self.points.len() - 1]
    }

    /// The point at arc length `s_m` (clamped to the path), linearly interpolated between the
    /// two neighbouring samples (heading along the shorter turn). Between samples Δs apart on
    /// an arc of radius R the interpolated position is off the arc by at most Δs²/(8R):
    /// 1.2 mm for the planner's 0.25 m samples on its tightest (6.77 m) primitive.
    pub fn sample_at(&self, s_m: f64) -> PathPoint {
        let s = if s_m.is_nan() {
            0.0
        } else {
            s_m.clamp(0.0, self.length_m())
        };
        // First index whose s exceeds the query; the bracketing pair is (i - 1, i).
        let i = self.points.partition_point(|p| p.s_m <= s);
        if i == 0 {
            return self.points[0];
        }
        if i >= self.points.len() {
            return self.end();
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        let f = (s - a.s_m) / (b.s_m - a.s_m);
        PathPoint {
            x_m: a.x_m + (b.x_m - a.x_m) * f,
            y_m: a.y_m + (b.y_m - a.y_m) * f,
            heading_rad: wrap_angle(a.heading_rad + angle_diff(b.heading_rad, a.heading_rad) * f),
            s_m: s,
            curvature_per_m: a.curvature_per_m,
        }
    }

    /// The nearest point of the path to `point`. With `hint_s_m` (e.g. the previous step's
    /// projection) only the stretch from 2 m behind to 10 m ahead of the hint is searched,
    /// which keeps the tracker on the right part of a path that passes near itself; without,
    /// the whole path. Ties go to the smaller arc length.
    pub fn project(&self, point: Point, hint_s_m: Option<f64>) -> Projection {
        let (lo, hi) = match hint_s_m {
            Some(h) if h.is_finite() => {
                // From the last point before `h - behind` to the first at or after `h + ahead`.
                let lo = self
                    .points
                    .partition_point(|p| p.s_m < h - PROJECT_BEHIND_M);
                let hi = self.points.partition_point(|p| p.s_m < h + PROJECT_AHEAD_M);
                (lo.saturating_sub(1), hi.min(self.points.len() - 1))
            }
            _ => (0, self.points.len() - 1),
        };
        let mut best_s = self.points[lo].s_m;
        let mut best_d2 = (self.points[lo].position() - point).norm_squared();
        for i in lo..hi {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab: Vec2 = b.position() - a.position();
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 {
                ((point - a.position()).dot(&ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let foot = a.position() + ab * t;
            let d2 = (point - foot).norm_squared();
            if d2 < best_d2 {
                best_d2 = d2;
                best_s = a.s_m + (b.s_m - a.s_m) * t;
            }
        }
        let nearest = self.sample_at(best_s);
        let left = Vec2::new(-nearest.heading_rad.sin(), nearest.heading_rad.cos());
        Projection {
            s_m: best_s,
            lateral_error_m: (point - nearest.position()).dot(&left),
            distance_m: best_d2.sqrt(),
        }
    }

    /// The path cut at arc length `s_m` (clamped to the path): its points up to there and an
    /// interpolated end point. Used to stop the ego short of a predicted conflict.
    pub fn truncated(&self, s_m: f64) -> Path {
        let end = self.sample_at(s_m);
        let mut points: Vec<PathPoint> = self
            .points
            .iter()
            .copied()
            .take_while(|p| p.s_m < end.s_m)
            .collect();
        if points.is_empty() || end.s_m > points[points.len() - 1].s_m {
            points.push(end);
        }
        let segments = self
            .segments
            .iter()
            .filter(|seg| seg.start_s_m < end.s_m || (seg.start_s_m == 0.0 && end.s_m == 0.0))
            .map(|seg| PathSegment {
                length_m: seg.length_m.min(end.s_m - seg.start_s_m),
                ..*seg
            })
            .collect();
        Path { points, segments }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const QUARTER_SAMPLES: usize = 64;

    #[test]
    fn a_path_from_arcs_lies_on_the_arcs_and_keeps_their_curvature() {
        // A straight 5 m along +y from the origin, then a quarter circle of radius 10 m to
        // the left: it ends at (-10, 15) heading -x.
        let start = Pose::new(0.0, 0.0, FRAC_PI_2);
        let arcs = [(0.0, 5.0), (0.1, 10.0 * FRAC_PI_2)];
        let path = Path::from_arcs(start, &arcs, 0.25).expect("a path");
        let end = path.end();
        assert!(
            (end.x_m + 10.0).abs() < 1e-9 && (end.y_m - 15.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!((angle_diff(end.heading_rad, std::f64::consts::PI)).abs() < 1e-9);
        assert!((path.length_m() - (5.0 + 10.0 * FRAC_PI_2)).abs() < 1e-9);
        assert_eq!(path.segments().len(), 2);
        assert_eq!(path.sample_at(2.0).curvature_per_m, 0.0);
        assert_eq!(path.sample_at(6.0).curvature_per_m, 0.1);
        for p in path.points().iter().filter(|p| p.s_m > 5.0) {
            let r = (p.x_m + 10.0).hypot(p.y_m - 5.0);
            assert!((r - 10.0).abs() < 1e-9, "{p:?}");
        }
        assert!(Path::from_arcs(start, &[], 0.25).is_err());
        assert!(Path::from_arcs(start, &[(0.1, -1.0)], 0.25).is_err());
        assert!(Path::from_arcs(start, &arcs, 0.0).is_err());
    }

    /// A quarter circle of radius 10 m around the origin, from (10, 0) heading +y, sampled
    /// every π/128 rad of heading (0.245 m).
    fn quarter_circle() -> Path {
        let r = 10.0;
        let n = QUARTER_SAMPLES;
        let total = FRAC_PI_2;
        let points = (0..=n)
            .map(|j| {
                let phi = total * j as f64 / n as f64;
                PathPoint {
                    x_m: r * phi.cos(),
                    y_m: r * phi.sin(),
                    heading_rad: phi + FRAC_PI_2,
                    s_m: r * phi,
                    curvature_per_m: 1.0 / r,
                }
            })
            .collect();
        Path::from_parts(
            points,
            vec![PathSegment {
                steering_rad: 0.0,
                curvature_per_m: 0.1,
                start_s_m: 0.0,
                length_m: r * total,
            }],
        )
    }

    #[test]
    fn straight_path_is_evenly_sampled() {
        let p = Path::straight(Point::new(2.0, -22.0), Point::new(2.0, 22.0), 0.25)
            .expect("valid straight");
        assert_eq!(p.points().len(), 177);
        assert_eq!(p.length_m(), 44.0);
        assert!(p.points().iter().all(|q| q.x_m == 2.0));
        assert!((p.start().heading_rad - FRAC_PI_2).abs() < 1e-15);
        assert_eq!(p.segments().len(), 1);
        let mid = p.sample_at(10.1);
        assert!((mid.y_m + 11.9).abs() < 1e-12 && mid.x_m == 2.0);
        assert_eq!(
            Path::straight(Point::new(1.0, 1.0), Point::new(1.0, 1.0), 0.25),
            Err(PathError::DegenerateStraight)
        );
        assert_eq!(
            Path::straight(Point::new(0.0, 0.0), Point::new(1.0, 1.0), 0.0),
            Err(PathError::BadSpacing(0.0))
        );
    }

    #[test]
    fn sample_at_clamps_and_interpolates() {
        let p = quarter_circle();
        assert_eq!(p.sample_at(-3.0), p.start());
        assert_eq!(p.sample_at(1e9), p.end());
        assert_eq!(p.sample_at(f64::NAN), p.start());
        // Mid-way between samples the chord is at most Δs²/(8R) inside the arc.
        let ds = 10.0 * FRAC_PI_2 / QUARTER_SAMPLES as f64;
        let q = p.sample_at(2.5 * ds);
        let r = q.position().coords.norm();
        assert!(r < 10.0 && 10.0 - r <= ds * ds / 80.0 + 1e-12, "{r}");
        let phi = 2.5 * ds / 10.0;
        assert!((q.heading_rad - (phi + FRAC_PI_2)).abs() < 1e-12);
    }

    #[test]
    fn projection_gives_arc_length_and_signed_lateral_error() {
        let p = Path::straight(Point::new(0.0, 0.0), Point::new(0.0, 20.0), 0.25)
            .expect("valid straight");
        // Heading +y: left is -x.
        let pr = p.project(Point::new(-0.5, 7.3), None);
        assert!((pr.s_m - 7.3).abs() < 1e-12 && (pr.lateral_error_m - 0.5).abs() < 1e-12);
        let pr = p.project(Point::new(0.3, 7.3), Some(7.0));
        assert!((pr.s_m - 7.3).abs() < 1e-12 && (pr.lateral_error_m + 0.3).abs() < 1e-12);
        // Beyond the end: clamped to the end; the distance counts the overshoot.
        let pr = p.project(Point::new(0.0, 23.0), None);
        assert_eq!(pr.s_m, 20.0);
        assert!((pr.distance_m - 3.0).abs() < 1e-12 && pr.lateral_error_m.abs() < 1e-12);
        // On the circle: a point 1 m outside the arc is 1 m to its right. Projecting onto
        // chords Δφ apart shifts s by up to |lateral| · Δφ / 2 (0.012 m here).
        let c = quarter_circle();
        let phi: f64 = 0.6;
        let pr = c.project(Point::new(11.0 * phi.cos(), 11.0 * phi.sin()), Some(5.0));
        assert!((pr.s_m - 6.0).abs() < 0.02, "{}", pr.s_m);
        assert!(
            (pr.lateral_error_m + 1.0).abs() < 0.01,
            "{}",
            pr.lateral_error_m
        );
    }

    #[test]
    fn projection_hint_limits_the_search_window() {
        // Far from the hint the nearest point within the window wins, not the global one.
        let p = Path::straight(Point::new(0.0, 0.0), Point::new(0.0, 40.0), 0.25)
            .expect("valid straight");
        let pr = p.project(Point::new(0.0, 35.0), Some(5.0));
        assert!((pr.s_m - 15.0).abs() < 1e-12, "{}", pr.s_m);
        assert!((p.project(Point::new(0.0, 35.0), None).s_m - 35.0).abs() < 1e-12);
    }

    #[test]
    fn truncation_ends_exactly_at_the_cut() {
        let p = Path::straight(Point::new(0.0, 0.0), Point::new(0.0, 10.0), 0.25)
            .expect("valid straight");
        let t = p.truncated(3.1);
        assert!((t.length_m() - 3.1).abs() < 1e-12);
        assert_eq!(t.points().len(), 14);
        assert!((t.end().y_m - 3.1).abs() < 1e-12);
        assert!((t.segments()[0].length_m - 3.1).abs() < 1e-12);
        let whole = p.truncated(100.0);
        assert_eq!(whole, p);
        let none = p.truncated(0.0);
        assert_eq!(none.points().len(), 1);
        assert_eq!(none.length_m(), 0.0);
    }
}
