//! The road frame: a reference line with arc length `s` along it and a signed lateral offset
//! `d` from it, positive to the left of its direction (counter-clockwise from the tangent).
//!
//! A reference line is a polyline of straight pieces. Beyond its first and last points it goes
//! on along its end tangents, so every point of the plane has a station, and a straight line
//! (one piece) is the whole infinite line. Curved lines (issue 20's maps) are polylines fine
//! enough for their curvature, or piecewise arcs added here.
//!
//! Exactness matters: the paper's road runs along +y with its centre line on x = c. Its
//! reference line starts at (c, 0) with the tangent (0, 1) exactly (quarter turns are exact,
//! not `cos(pi/2)`), so `s = y` and `d = -(x - c)` bit for bit, and the runs on that road give
//! the same bytes as before the frame existed.

use crate::geom::{Point, Pose, Vec2, wrap_angle};

/// A position in road coordinates, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Station {
    /// Arc length along the reference line, m.
    pub s_m: f64,
    /// Signed lateral offset, m: positive to the left of the line's direction.
    pub d_m: f64,
}

/// A pose in road coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePose {
    pub s_m: f64,
    pub d_m: f64,
    /// Heading relative to the line's tangent at `s_m`, counter-clockwise, in (-pi, pi].
    pub heading_rad: f64,
}

/// Why a reference line cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameError {
    TooFewPoints(usize),
    NotFinite {
        index: usize,
    },
    /// Two consecutive points coincide (closer than 1 mm).
    RepeatedPoint {
        index: usize,
    },
}

impl std::fmt::Display for FrameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrameError::TooFewPoints(n) => {
                write!(f, "a reference line needs at least 2 points, got {n}")
            }
            FrameError::NotFinite { index } => {
                write!(f, "point {index} of the reference line is not finite")
            }
            FrameError::RepeatedPoint { index } => write!(
                f,
                "points {} and {index} of the reference line coincide (closer than 1 mm)",
                index - 1
            ),
        }
    }
}

impl std::error::Error for FrameError {}

#[derive(Debug, Clone, PartialEq)]
struct Piece {
    start: Point,
    /// Unit vector along the piece.
    tangent: Vec2,
    start_s_m: f64,
    length_m: f64,
}

/// A reference line (see the module's documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceLine {
    pieces: Vec<Piece>,
}

/// The unit vector at `heading_deg` (counter-clockwise from +x), exact at quarter turns.
pub fn unit_at_degrees(heading_deg: f64) -> Vec2 {
    let turns = heading_deg.rem_euclid(360.0);
    match turns {
        0.0 => Vec2::new(1.0, 0.0),
        90.0 => Vec2::new(0.0, 1.0),
        180.0 => Vec2::new(-1.0, 0.0),
        270.0 => Vec2::new(0.0, -1.0),
        _ => {
            let r = heading_deg.to_radians();
            Vec2::new(r.cos(), r.sin())
        }
    }
}

fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl ReferenceLine {
    /// The straight line through `origin` (where `s = 0`) at `heading_deg`, counter-clockwise
    /// from +x.
    pub fn straight(origin: Point, heading_deg: f64) -> ReferenceLine {
        ReferenceLine {
            pieces: vec![Piece {
                start: origin,
                tangent: unit_at_degrees(heading_deg),
                start_s_m: 0.0,
                length_m: f64::INFINITY,
            }],
        }
    }

    /// The polyline through `points`, with `s = 0` at the first.
    pub fn polyline(points: &[Point]) -> Result<ReferenceLine, FrameError> {
        if points.len() < 2 {
            return Err(FrameError::TooFewPoints(points.len()));
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(FrameError::NotFinite { index });
        }
        let mut pieces = Vec::with_capacity(points.len() - 1);
        let mut s_m = 0.0;
        for (i, w) in points.windows(2).enumerate() {
            let along = w[1] - w[0];
            let length_m = along.norm();
            if length_m < 1e-3 {
                return Err(FrameError::RepeatedPoint { index: i + 1 });
            }
            pieces.push(Piece {
                start: w[0],
                tangent: along / length_m,
                start_s_m: s_m,
                length_m,
            });
            s_m += length_m;
        }
        Ok(ReferenceLine { pieces })
    }

    /// The line's length from its first point to its last, m (infinite for a straight line).
    pub fn length_m(&self) -> f64 {
        let last = self.pieces.last().expect("a line has a piece");
        last.start_s_m + last.length_m
    }

    /// The piece holding arc length `s_m` (the first or last one beyond the ends).
    fn piece_at(&self, s_m: f64) -> &Piece {
        let i = self.pieces.partition_point(|p| p.start_s_m <= s_m);
        &self.pieces[i.saturating_sub(1)]
    }

    /// The point at station (`s_m`, `d_m`).
    pub fn point_at(&self, s_m: f64, d_m: f64) -> Point {
        let p = self.piece_at(s_m);
        let along = s_m - p.start_s_m;
        let normal = Vec2::new(-p.tangent.y, p.tangent.x);
        Point::new(
            p.start.x + along * p.tangent.x + d_m * normal.x,
            p.start.y + along * p.tangent.y + d_m * normal.y,
        )
    }

    /// The unit tangent at arc length `s_m`.
    pub fn tangent_at(&self, s_m: f64) -> Vec2 {
        self.piece_at(s_m).tangent
    }

    /// The unit normal (to the left) at arc length `s_m`.
    pub fn normal_at(&self, s_m: f64) -> Vec2 {
        let t = self.tangent_at(s_m);
        Vec2::new(-t.y, t.x)
    }

    /// The line's heading at arc length `s_m`, rad counter-clockwise from +x.
    pub fn heading_at_rad(&self, s_m: f64) -> f64 {
        let t = self.tangent_at(s_m);
        t.y.atan2(t.x)
    }

    /// The curvature at arc length `s_m`, 1/m, positive turning left: zero along a straight
    /// piece (a polyline's curvature sits in its corners).
    pub fn curvature_at(&self, _s_m: f64) -> f64 {
        0.0
    }

    /// The station of `p`: the nearest point of the line (the first piece of equal distance),
    /// with `d` the signed distance to it.
    pub fn project(&self, p: Point) -> Station {
        let last = self.pieces.len() - 1;
        let mut best: Option<(f64, Station)> = None;
        for (i, piece) in self.pieces.iter().enumerate() {
            let rel = p - piece.start;
            let along = rel.dot(&piece.tangent);
            let lo = if i == 0 { f64::NEG_INFINITY } else { 0.0 };
            let hi = if i == last {
                f64::INFINITY
            } else {
                piece.length_m
            };
            let clamped = along.clamp(lo, hi);
            let side = cross(piece.tangent, rel);
            let (distance_m, d_m) = if clamped == along {
                // Beside the piece: the offset is the perpendicular one, exactly.
                (side.abs(), side)
            } else {
                let foot = piece.start + clamped * piece.tangent;
                let away = (p - foot).norm();
                (away, if side < 0.0 { -away } else { away })
            };
            if best.is_none_or(|(b, _)| distance_m < b) {
                best = Some((
                    distance_m,
                    Station {
                        s_m: piece.start_s_m + clamped,
                        d_m,
                    },
                ));
            }
        }
        best.expect("a line has a piece").1
    }

    /// The pose `pose` in road coordinates.
    pub fn project_pose(&self, pose: &Pose) -> FramePose {
        let st = self.project(pose.position());
        FramePose {
            s_m: st.s_m,
            d_m: st.d_m,
            heading_rad: wrap_angle(pose.heading_rad - self.heading_at_rad(st.s_m)),
        }
    }

    /// The pose in the world of a road-frame pose.
    pub fn pose_at(&self, fp: &FramePose) -> Pose {
        let p = self.point_at(fp.s_m, fp.d_m);
        Pose {
            x_m: p.x,
            y_m: p.y,
            heading_rad: wrap_angle(self.heading_at_rad(fp.s_m) + fp.heading_rad),
        }
    }

    /// Whether a world heading runs with the line's direction at `s_m` (within a right angle
    /// of its tangent): how a road user's direction of travel is read.
    pub fn runs_along(&self, s_m: f64, heading_rad: f64) -> bool {
        let t = self.tangent_at(s_m);
        heading_rad.cos() * t.x + heading_rad.sin() * t.y >= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_road_line_gives_s_y_and_d_minus_x_bit_for_bit() {
        let centre_x_m = 0.0;
        let line = ReferenceLine::straight(Point::new(centre_x_m, 0.0), 90.0);
        for &(x, y) in &[
            (1.5, -22.0),
            (-0.1, 0.1),
            (3.999, 17.3),
            (-1e-9, 1e4),
            (2.0, -0.0),
        ] {
            let st = line.project(Point::new(x, y));
            assert_eq!(st.s_m, y, "s of ({x}, {y})");
            assert_eq!(st.d_m, -(x - centre_x_m), "d of ({x}, {y})");
            let back = line.point_at(st.s_m, st.d_m);
            assert_eq!((back.x, back.y), (x, y));
        }
        // A centre line off x = 0: d = -(x - c), exactly as the offset from the centre.
        let shifted = ReferenceLine::straight(Point::new(0.3, 0.0), 90.0);
        assert_eq!(shifted.project(Point::new(1.7, 5.0)).d_m, -(1.7 - 0.3));
        assert_eq!(line.heading_at_rad(3.0), std::f64::consts::FRAC_PI_2);
        assert!(line.length_m().is_infinite());
    }

    #[test]
    fn a_turned_line_is_the_straight_one_turned() {
        // 30 degrees, origin (10, -5): the point 3 m along and 2 m to the left.
        let line = ReferenceLine::straight(Point::new(10.0, -5.0), 30.0);
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let p = Point::new(10.0 + 3.0 * c - 2.0 * s, -5.0 + 3.0 * s + 2.0 * c);
        let st = line.project(p);
        assert!(
            (st.s_m - 3.0).abs() < 1e-12 && (st.d_m - 2.0).abs() < 1e-12,
            "{st:?}"
        );
        let pose = Pose {
            x_m: p.x,
            y_m: p.y,
            heading_rad: 30f64.to_radians() + 0.25,
        };
        let fp = line.project_pose(&pose);
        assert!((fp.heading_rad - 0.25).abs() < 1e-12);
        let back = line.pose_at(&fp);
        assert!((back.x_m - pose.x_m).abs() < 1e-12 && (back.y_m - pose.y_m).abs() < 1e-12);
        assert!(line.runs_along(0.0, 30f64.to_radians()));
        assert!(!line.runs_along(0.0, 30f64.to_radians() + 3.0));
    }

    #[test]
    fn a_polyline_measures_arc_length_across_its_corners() {
        // An L: 10 m east, then 5 m north.
        let line = ReferenceLine::polyline(&[
            Point::new(0.0, 0.0),
            Point::new(10.0, 0.0),
            Point::new(10.0, 5.0),
        ])
        .expect("an L is a line");
        assert_eq!(line.length_m(), 15.0);
        let st = line.project(Point::new(9.0, 2.0)); // 1 m west of the second leg
        assert_eq!((st.s_m, st.d_m), (12.0, 1.0));
        let st = line.project(Point::new(4.0, -1.0)); // right of the first leg
        assert_eq!((st.s_m, st.d_m), (4.0, -1.0));
        // Outside the corner: the nearest point is the corner, d the distance to it.
        let st = line.project(Point::new(13.0, -4.0));
        assert_eq!((st.s_m, st.d_m), (10.0, -5.0));
        // Beyond the ends the line goes on along its end tangents.
        assert_eq!(line.project(Point::new(-3.0, 1.0)).s_m, -3.0);
        assert_eq!(line.project(Point::new(10.0, 9.0)).s_m, 19.0);
        let p = line.point_at(12.0, 1.0);
        assert_eq!((p.x, p.y), (9.0, 2.0));
        assert_eq!(line.curvature_at(5.0), 0.0);
    }

    #[test]
    fn bad_polylines_are_refused_with_their_point() {
        assert_eq!(
            ReferenceLine::polyline(&[Point::new(0.0, 0.0)]),
            Err(FrameError::TooFewPoints(1))
        );
        assert_eq!(
            ReferenceLine::polyline(&[Point::new(0.0, 0.0), Point::new(0.0, 0.0)]),
            Err(FrameError::RepeatedPoint { index: 1 })
        );
        let err = ReferenceLine::polyline(&[Point::new(0.0, 0.0), Point::new(f64::NAN, 1.0)])
            .expect_err("a NaN is refused");
        assert_eq!(
            err.to_string(),
            "point 1 of the reference line is not finite"
        );
    }
}
