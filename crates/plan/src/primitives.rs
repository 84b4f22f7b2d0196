//! Motion primitives: arcs of the kinematic bicycle model with its reference point at the rear
//! axle, `ẋ = v cos ψ, ẏ = v sin ψ, ψ̇ = v tan δ / L`. At constant steering δ the curvature is
//! `κ = tan δ / L` and the exact solution is a circular arc (a straight line for δ = 0), so
//! the samples below are the model's exact states, not an approximation.

use reasonable_base::geom::Pose;

/// One sample along a primitive, in the frame of the primitive's start pose (x forward,
/// y left, origin at the start's rear axle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalSample {
    /// Arc length from the primitive's start, metres.
    pub s_m: f64,
    pub forward_m: f64,
    pub left_m: f64,
    /// Heading change from the start, radians (`κ s`).
    pub heading_change_rad: f64,
    /// `cos` and `sin` of `heading_change_rad`, kept so the search does no trigonometry.
    pub(crate) cos: f64,
    pub(crate) sin: f64,
}

/// A constant-steering arc of the bicycle model, sampled evenly from s = 0 to its length.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    pub steering_rad: f64,
    pub curvature_per_m: f64,
    pub length_m: f64,
    /// Samples at s = 0, Δs, 2Δs, ..., length; `samples[0]` is the start itself.
    pub samples: Vec<LocalSample>,
}

impl Primitive {
    /// The arc for steering `steering_rad` on a vehicle with wheelbase `wheelbase_m`, of
    /// `length_m`, sampled at the largest spacing <= `max_spacing_m` that divides it evenly.
    /// Inputs are validated by the planner's settings (finite, positive, |δ| < π/2).
    pub fn new(steering_rad: f64, wheelbase_m: f64, length_m: f64, max_spacing_m: f64) -> Self {
        let curvature_per_m = steering_rad.tan() / wheelbase_m;
        let n = ((length_m / max_spacing_m).ceil() as usize).max(1);
        let samples = (0..=n)
            .map(|j| {
                // j / n * length is exact at both ends.
                let s_m = length_m * j as f64 / n as f64;
                local_arc(curvature_per_m, s_m)
            })
            .collect();
        Self {
            steering_rad,
            curvature_per_m,
            length_m,
            samples,
        }
    }

    /// Distance between consecutive samples, metres.
    pub fn spacing_m(&self) -> f64 {
        self.length_m / (self.samples.len() - 1).max(1) as f64
    }

    /// The pose reached from `start` after the sample `sample`, in the world.
    pub fn pose_at(&self, start: &Pose, sample: &LocalSample) -> Pose {
        let p = start.pos_in_world(sample.forward_m, sample.left_m);
        Pose::new(
            p.x,
            p.y,
            reasonable_base::geom::wrap_angle(start.heading_rad + sample.heading_change_rad),
        )
    }

    /// The end pose of the primitive from `start`.
    pub fn end_pose(&self, start: &Pose) -> Pose {
        match self.samples.last() {
            Some(last) => self.pose_at(start, last),
            None => *start,
        }
    }
}

/// The rear axle's state after `s_m` metres of an arc of curvature `κ` from the origin,
/// heading 0: `(sin κs / κ, (1 - cos κs) / κ, κs)`.
fn local_arc(curvature_per_m: f64, s_m: f64) -> LocalSample {
    let k = curvature_per_m;
    let phi = k * s_m;
    let (sin, cos) = phi.sin_cos();
    let (forward_m, left_m) = if k.abs() < 1e-9 {
        // Series of the arc for |κ s| tiny; exact (s, 0) for a straight line.
        (s_m - k * k * s_m.powi(3) / 6.0, 0.5 * k * s_m * s_m)
    } else {
        // 1 - cos φ = 2 sin²(φ/2) avoids cancellation for small φ.
        let half = 0.5 * phi;
        (sin / k, 2.0 * half.sin().powi(2) / k)
    };
    LocalSample {
        s_m,
        forward_m,
        left_m,
        heading_change_rad: phi,
        cos,
        sin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_base::geom::angle_diff;
    use std::f64::consts::FRAC_PI_2;

    /// Integrates the rear-axle bicycle model with RK4 at unit speed.
    fn integrate_bicycle(start: Pose, steering_rad: f64, wheelbase_m: f64, s_m: f64) -> Pose {
        let steps = 20_000;
        let h = s_m / steps as f64;
        let rate = steering_rad.tan() / wheelbase_m;
        let f = |psi: f64| (psi.cos(), psi.sin(), rate);
        let (mut x, mut y, mut psi) = (start.x_m, start.y_m, start.heading_rad);
        for _ in 0..steps {
            let k1 = f(psi);
            let k2 = f(psi + 0.5 * h * k1.2);
            let k3 = f(psi + 0.5 * h * k2.2);
            let k4 = f(psi + h * k3.2);
            x += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            y += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            psi += h * rate;
        }
        Pose::new(x, y, psi)
    }

    #[test]
    fn radii_match_reference_facts() {
        // Radii 1/κ = L / tan δ for δ = 0.1 .. 0.4 rad, L = 2.86 m: 28.5 / 14.1 / 9.25 / 6.77 m.
        for (delta, radius) in [(0.1, 28.5), (0.2, 14.1), (0.3, 9.25), (0.4, 6.77)] {
            let p = Primitive::new(delta, 2.86, 5.0, 0.25);
            assert!(
                (1.0 / p.curvature_per_m - radius).abs() < 0.01 * radius,
                "{delta}"
            );
        }
    }

    #[test]
    fn arcs_equal_the_integrated_bicycle_model() {
        let start = Pose::new(2.0, -22.0, FRAC_PI_2);
        for delta in [0.0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4, -0.4] {
            let p = Primitive::new(delta, 2.86, 5.0, 0.25);
            assert_eq!(p.samples.len(), 21);
            assert!((p.spacing_m() - 0.25).abs() < 1e-15);
            for sample in [&p.samples[7], &p.samples[20]] {
                let exact = p.pose_at(&start, sample);
                let reference = integrate_bicycle(start, delta, 2.86, sample.s_m);
                // RK4 at h = 0.25 mm is accurate to far below 1e-9 m.
                assert!((exact.x_m - reference.x_m).abs() < 1e-9, "δ {delta}");
                assert!((exact.y_m - reference.y_m).abs() < 1e-9, "δ {delta}");
                // The reference heading sums 20 000 increments: rounding ~1e-13.
                assert!(angle_diff(exact.heading_rad, reference.heading_rad).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn arc_geometry_closed_form() {
        // δ = 0.4: heading change κ ℓ, chord 2 R sin(κℓ / 2), positive steering turns left.
        let p = Primitive::new(0.4, 2.86, 5.0, 0.25);
        let end = p.samples[20];
        let k = 0.4_f64.tan() / 2.86;
        assert!((end.heading_change_rad - 5.0 * k).abs() < 1e-15);
        let chord = end.forward_m.hypot(end.left_m);
        assert!((chord - 2.0 / k * (2.5 * k).sin()).abs() < 1e-12);
        assert!(end.left_m > 0.0);
        let straight = Primitive::new(0.0, 2.86, 5.0, 0.3);
        // ceil(5 / 0.3) = 17 intervals.
        assert_eq!(straight.samples.len(), 18);
        assert_eq!(straight.samples[17].forward_m, 5.0);
        assert_eq!(straight.samples[17].left_m, 0.0);
        let e = straight.end_pose(&Pose::new(0.0, 0.0, 0.0));
        assert_eq!((e.x_m, e.y_m, e.heading_rad), (5.0, 0.0, 0.0));
    }
}
