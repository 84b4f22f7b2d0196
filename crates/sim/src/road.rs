//! The road: a two-way road whose centre line is a reference line ([`ReferenceLine`]); the
//! ego's own lane(s) lie to the right of it (traffic along its direction), the oncoming
//! lane(s) to the left, and pavements (not drivable) beyond both edges. Every lane question
//! is answered in road coordinates (arc length `s`, offset `d`), so nothing outside this
//! module needs to know the line's direction. Today's road is the paper's: a straight line
//! along +y through (`centre_line_x_m`, 0), where `s = y` and `d = -(x - centre_line_x_m)`
//! exactly. Its ends are open: `start_y_m .. start_y_m + length_m` is the stretch of
//! interest (vehicles may stand beyond it, as the goal pose does).
//!
//! Still in world x and y (the next step of the road frame): the boxes of
//! [`Road::oncoming_lanes`], [`Road::pavements`] and [`Road::lane_x_m`], which the planner's
//! map, the reference builder and the agents' lane keeping read.

use serde::{Deserialize, Serialize};

use reasonable_base::frame::{ReferenceLine, Station};
use reasonable_base::geom::{Aabb, Point};
use reasonable_base::settings::{SettingError, Validator};

/// Road geometry, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadSettings {
    /// Width of every lane, m. Paper: 4.0.
    pub lane_width_m: f64,
    /// Lanes in each direction. Paper: 1.
    pub lanes_each_way: u32,
    /// Lateral position of the centre line, m. Paper: 0.
    pub centre_line_x_m: f64,
    /// Longitudinal start of the road, m. Paper: -22.
    pub start_y_m: f64,
    /// Length of the road, m. Paper: 44.
    pub length_m: f64,
    /// Width of the pavement beside each edge, m (not drivable). Paper: 3.
    pub pavement_width_m: f64,
    /// The speed limit, km/h. The paper gives none; 30 is its car's top speed.
    pub speed_limit_kmh: f64,
}

impl Default for RoadSettings {
    fn default() -> Self {
        Self {
            lane_width_m: 4.0,
            lanes_each_way: 1,
            centre_line_x_m: 0.0,
            start_y_m: -22.0,
            length_m: 44.0,
            pavement_width_m: 3.0,
            speed_limit_kmh: 30.0,
        }
    }
}

impl RoadSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("lane_width_m", self.lane_width_m, 1.0, 10.0);
        v.check_count("lanes_each_way", self.lanes_each_way as usize, 1, 4);
        v.check_range("centre_line_x_m", self.centre_line_x_m, -1e4, 1e4);
        v.check_range("start_y_m", self.start_y_m, -1e5, 1e5);
        v.check_range("length_m", self.length_m, 1.0, 1e5);
        v.check_range("pavement_width_m", self.pavement_width_m, 0.0, 50.0);
        v.check_range("speed_limit_kmh", self.speed_limit_kmh, 1.0, 200.0);
        v.finish()
    }
}

/// The road, derived from [`RoadSettings`].
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    pub settings: RoadSettings,
    /// The centre line, directed as the ego's own traffic.
    centre_line: ReferenceLine,
}

/// Far enough beyond the road's ends to stand for "open" in boxes, m.
const OPEN_END_M: f64 = 1e4;

impl Road {
    pub fn new(settings: RoadSettings) -> Self {
        let centre_line = ReferenceLine::straight(Point::new(settings.centre_line_x_m, 0.0), 90.0);
        Self {
            settings,
            centre_line,
        }
    }

    /// The centre line, directed as the ego's own traffic: `d > 0` is the oncoming side.
    pub fn centre_line(&self) -> &ReferenceLine {
        &self.centre_line
    }

    /// Where `p` is in road coordinates.
    pub fn station(&self, p: Point) -> Station {
        self.centre_line.project(p)
    }

    /// How far `p` is along the road from its frame's origin, m (the paper's road: `y`).
    pub fn along_m(&self, p: Point) -> f64 {
        self.station(p).s_m
    }

    /// Whether a road user heading `heading_rad` (world, counter-clockwise from +x) at `p`
    /// travels with the ego's traffic (within a right angle of the road's direction).
    pub fn runs_with_traffic(&self, p: Point, heading_rad: f64) -> bool {
        self.centre_line
            .runs_along(self.station(p).s_m, heading_rad)
    }

    /// The road's direction at `p`, rad counter-clockwise from +x.
    pub fn heading_at_rad(&self, p: Point) -> f64 {
        self.centre_line.heading_at_rad(self.station(p).s_m)
    }

    pub fn centre_line_x_m(&self) -> f64 {
        self.settings.centre_line_x_m
    }

    /// Half the carriageway width (all lanes of one direction), m.
    pub fn half_width_m(&self) -> f64 {
        self.settings.lane_width_m * f64::from(self.settings.lanes_each_way)
    }

    /// Lateral bounds of the drivable carriageway, m.
    pub fn drivable_x_m(&self) -> (f64, f64) {
        let c = self.centre_line_x_m();
        (c - self.half_width_m(), c + self.half_width_m())
    }

    /// Longitudinal stretch of interest, m.
    pub fn y_range_m(&self) -> (f64, f64) {
        (
            self.settings.start_y_m,
            self.settings.start_y_m + self.settings.length_m,
        )
    }

    /// The oncoming carriageway (open-ended along y): the traffic-rule region.
    pub fn oncoming_lanes(&self) -> Aabb {
        let (min_x, _) = self.drivable_x_m();
        Aabb {
            min_x_m: min_x,
            max_x_m: self.centre_line_x_m(),
            min_y_m: -OPEN_END_M,
            max_y_m: OPEN_END_M,
        }
    }

    /// The pavements beside both edges (open-ended along y).
    pub fn pavements(&self) -> [Aabb; 2] {
        let (min_x, max_x) = self.drivable_x_m();
        let w = self.settings.pavement_width_m;
        [
            Aabb {
                min_x_m: min_x - w,
                max_x_m: min_x,
                min_y_m: -OPEN_END_M,
                max_y_m: OPEN_END_M,
            },
            Aabb {
                min_x_m: max_x,
                max_x_m: max_x + w,
                min_y_m: -OPEN_END_M,
                max_y_m: OPEN_END_M,
            },
        ]
    }

    /// Signed lateral displacement of `p` from the centre line, positive on the ego's own
    /// side (to the right of the road's direction), m.
    pub fn offset_from_centre_m(&self, p: Point) -> f64 {
        -self.station(p).d_m
    }

    /// How far `p` is inside the carriageway's nearer edge, m (negative: off the road by
    /// that much).
    pub fn inside_edge_m(&self, p: Point) -> f64 {
        self.half_width_m() - self.offset_from_centre_m(p).abs()
    }

    /// The speed limit, m/s.
    pub fn speed_limit_mps(&self) -> f64 {
        reasonable_base::geom::kmh_to_mps(self.settings.speed_limit_kmh)
    }

    /// The lane `p` is in: the ego's own lanes (traffic along the road's direction) are 1 to
    /// `lanes_each_way` counted from the kerb (1 is the kerb lane, the highest is next to the
    /// centre line); the oncoming lanes (traffic against it) are -1 (next to the centre line)
    /// to `-lanes_each_way`; 0 is off the carriageway.
    pub fn lane_index(&self, p: Point) -> i32 {
        let n = self.settings.lanes_each_way as i32;
        let w = self.settings.lane_width_m;
        let from_centre = self.offset_from_centre_m(p);
        if self.is_off_road(p) {
            0
        } else if from_centre >= 0.0 {
            // floor(from_centre / w) lanes out from the centre; the kerb lane is 1.
            (n - (from_centre / w).floor() as i32).clamp(1, n)
        } else {
            -((-from_centre / w).floor() as i32 + 1).clamp(1, n)
        }
    }

    /// The lateral bounds of lane `index` (as [`Self::lane_index`] numbers them), m.
    pub fn lane_x_m(&self, index: i32) -> Option<(f64, f64)> {
        let n = self.settings.lanes_each_way as i32;
        let w = self.settings.lane_width_m;
        let c = self.centre_line_x_m();
        match index {
            1.. if index <= n => {
                let inner = c + f64::from(n - index) * w;
                Some((inner, inner + w))
            }
            ..=-1 if -index <= n => {
                let inner = c - f64::from(-index - 1) * w;
                Some((inner - w, inner))
            }
            _ => None,
        }
    }

    /// The lateral bounds of lane `index` (as [`Self::lane_index`] numbers them) as offsets
    /// from the centre line (positive on the ego's own side), m.
    pub fn lane_offsets_m(&self, index: i32) -> Option<(f64, f64)> {
        let n = self.settings.lanes_each_way as i32;
        let w = self.settings.lane_width_m;
        match index {
            1.. if index <= n => {
                let inner = f64::from(n - index) * w;
                Some((inner, inner + w))
            }
            ..=-1 if -index <= n => {
                let inner = -f64::from(-index - 1) * w;
                Some((inner - w, inner))
            }
            _ => None,
        }
    }

    /// Whether `p` is off the carriageway (on a pavement or beyond).
    pub fn is_off_road(&self, p: Point) -> bool {
        let from_centre = self.offset_from_centre_m(p);
        let half = self.half_width_m();
        from_centre < -half || from_centre > half
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_road_geometry() {
        let road = Road::new(RoadSettings::default());
        assert_eq!(road.drivable_x_m(), (-4.0, 4.0));
        assert_eq!(road.y_range_m(), (-22.0, 22.0));
        let [left, right] = road.pavements();
        assert_eq!((left.min_x_m, left.max_x_m), (-7.0, -4.0));
        assert_eq!((right.min_x_m, right.max_x_m), (4.0, 7.0));
        let oncoming = road.oncoming_lanes();
        assert_eq!((oncoming.min_x_m, oncoming.max_x_m), (-4.0, 0.0));
        let at = |x_m: f64| Point::new(x_m, 3.0);
        assert!(road.is_off_road(at(4.01)) && !road.is_off_road(at(3.99)));
        assert_eq!(road.offset_from_centre_m(at(-1.0)), -1.0);
        assert_eq!(
            (road.lane_index(at(2.0)), road.lane_index(at(-2.0))),
            (1, -1)
        );
        assert_eq!(road.lane_index(at(5.0)), 0);
        assert_eq!(road.inside_edge_m(at(3.5)), 0.5);
        assert_eq!(road.inside_edge_m(at(-4.25)), -0.25);
        assert_eq!(road.lane_offsets_m(-1), Some((-4.0, 0.0)));
        assert_eq!(road.along_m(Point::new(1.0, -7.5)), -7.5);
        assert!(road.runs_with_traffic(at(2.0), 1.6) && !road.runs_with_traffic(at(2.0), -1.6));
        assert_eq!(road.lane_x_m(1), Some((0.0, 4.0)));
        assert_eq!(road.lane_x_m(-1), Some((-4.0, 0.0)));
    }

    #[test]
    fn lanes_are_counted_from_the_kerb_and_the_centre_line() {
        let road = Road::new(RoadSettings {
            lanes_each_way: 2,
            ..Default::default()
        });
        // Own side: kerb lane 1 at x in [4, 8], lane 2 next to the centre line at [0, 4].
        let at = |x_m: f64| Point::new(x_m, -10.0);
        assert_eq!((road.lane_index(at(6.0)), road.lane_index(at(2.0))), (1, 2));
        assert_eq!(
            (road.lane_index(at(-2.0)), road.lane_index(at(-6.0))),
            (-1, -2)
        );
        assert_eq!(road.lane_offsets_m(1), Some((4.0, 8.0)));
        assert_eq!(road.lane_offsets_m(-2), Some((-8.0, -4.0)));
        assert_eq!(road.lane_x_m(1), Some((4.0, 8.0)));
        assert_eq!(road.lane_x_m(2), Some((0.0, 4.0)));
        assert_eq!(road.lane_x_m(-2), Some((-8.0, -4.0)));
        assert_eq!(road.lane_x_m(3), None);
    }

    #[test]
    fn a_shifted_centre_line_moves_every_lane_query_with_it() {
        let road = Road::new(RoadSettings {
            centre_line_x_m: 10.0,
            ..Default::default()
        });
        let at = |x_m: f64| Point::new(x_m, 0.0);
        assert_eq!(road.offset_from_centre_m(at(12.0)), 2.0);
        assert_eq!(
            (road.lane_index(at(12.0)), road.lane_index(at(8.0))),
            (1, -1)
        );
        assert!(road.is_off_road(at(14.5)) && road.is_off_road(at(5.5)));
        assert_eq!(road.lane_x_m(1), Some((10.0, 14.0)));
    }

    #[test]
    fn invalid_settings_name_their_keys() {
        let bad = RoadSettings {
            lane_width_m: 0.0,
            length_m: f64::NAN,
            ..Default::default()
        };
        let errors = bad.validate().expect_err("two invalid settings");
        let keys: Vec<_> = errors.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["lane_width_m", "length_m"]);
    }
}
