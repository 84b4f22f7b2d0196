//! Stochastic runs (`[noise]`, off when the section is left out): what the ego perceives of
//! the agents is their true state plus a bounded error drawn afresh every step, and the
//! agents' true motion may change speed and heading at random times within bounds. One
//! `seed` decides every draw: the same seed gives the same bytes, on any platform (ChaCha8,
//! a portable stream cipher, through `rand`).
//!
//! Observed: the agents' states the supervisor's signals, the planner, the reference builder
//! and the candidates' rollouts are computed from ([`Perception`]). True: the world that
//! decides collisions, and the clearances, gaps and times to contact of the summary.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use reasonable_base::geom::{Pose, kmh_to_mps};
use reasonable_base::settings::{SettingError, Validator};
use reasonable_sim::agent::{Agent, AgentState, Motion, Wander};
use reasonable_sim::road::Road;
use reasonable_sim::world::World;

/// The largest seed: every integer up to it is exact in a JSON number (a JavaScript client
/// reads it back unchanged), 2^53 - 1.
pub const MAX_SEED: u64 = (1 << 53) - 1;

/// `[noise]`: the seed and the bounds of every random draw. Each kind of noise is off (0)
/// unless given a bound; the seed is 0 unless given.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSettings {
    /// Decides every draw of the run, 0 ..= 2^53 - 1.
    pub seed: u64,
    pub perception: PerceptionNoise,
    pub motion: MotionNoise,
}

/// `[noise.perception]`: the error of what the ego sees of each agent, drawn every step
/// (both 0 by default: none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionNoise {
    /// The observed reference point is within this distance of the true one (uniform over
    /// the disc), m.
    pub position_m: f64,
    /// The observed speed of a moving agent is within ± this of the true one (uniform, never
    /// below 0; a standing agent is seen standing), km/h.
    pub speed_kmh: f64,
}

/// `[noise.motion]`: random changes of a moving constant-velocity agent's true motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionNoise {
    /// At each change the speed is drawn within ± this of the declared one (never below 0),
    /// km/h.
    pub speed_change_kmh: f64,
    /// At each change the heading is drawn within ± this of the declared one (an agent along
    /// the road keeps its body in its lane), degrees.
    pub heading_jitter_deg: f64,
    /// The mean time between changes (each interval uniform from 0.5 to 1.5 times it), s.
    pub change_interval_s: f64,
}

impl Default for MotionNoise {
    fn default() -> Self {
        Self {
            speed_change_kmh: 0.0,
            heading_jitter_deg: 0.0,
            change_interval_s: 2.0,
        }
    }
}

impl NoiseSettings {
    /// Every problem, keys relative to `noise`.
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        if self.seed > MAX_SEED {
            v.push(
                SettingError::new("seed", format!("{} is too large", self.seed))
                    .with_allowed(format!("0 ..= {MAX_SEED}")),
            );
        }
        let p = &self.perception;
        v.check_range("perception.position_m", p.position_m, 0.0, 10.0);
        v.check_range("perception.speed_kmh", p.speed_kmh, 0.0, 50.0);
        let m = &self.motion;
        v.check_range("motion.speed_change_kmh", m.speed_change_kmh, 0.0, 50.0);
        v.check_range("motion.heading_jitter_deg", m.heading_jitter_deg, 0.0, 45.0);
        v.check_range("motion.change_interval_s", m.change_interval_s, 0.1, 600.0);
        v.finish()
    }

    fn perceives(&self) -> bool {
        self.perception.position_m > 0.0 || self.perception.speed_kmh > 0.0
    }

    fn moves(&self) -> bool {
        self.motion.speed_change_kmh > 0.0 || self.motion.heading_jitter_deg > 0.0
    }

    /// The generator of one purpose: stream 0 is the perception, stream `1 + i` agent `i`'s
    /// motion, so that the draws of one never shift those of another.
    fn rng(&self, stream: u64) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(stream);
        rng
    }

    /// Gives the moving constant-velocity agents their random changes, up to `until_s`.
    pub fn apply_to_motion(&self, agents: &mut [Agent], road: &Road, until_s: f64) {
        if !self.moves() {
            return;
        }
        let changes = Wander {
            speed_change_mps: kmh_to_mps(self.motion.speed_change_kmh),
            heading_jitter_rad: self.motion.heading_jitter_deg.to_radians(),
            mean_interval_s: self.motion.change_interval_s,
        };
        for (i, agent) in agents.iter_mut().enumerate() {
            let mut rng = self.rng(1 + i as u64);
            agent.wander(&changes, road, until_s, || rng.random::<f64>());
        }
    }

    /// What the ego perceives, when this noise has a perception error (else the ego sees the
    /// truth and nothing is drawn).
    pub fn perception(&self, agents: &[Agent]) -> Option<Perception> {
        self.perceives().then(|| Perception {
            rng: self.rng(0),
            position_m: self.perception.position_m,
            speed_mps: kmh_to_mps(self.perception.speed_kmh),
            agents: agents.to_vec(),
            states: agents.iter().map(|a| a.state_at(0.0)).collect(),
            in_world: false,
        })
    }
}

/// The agents as the ego perceives them. [`Perception::perceive`] puts them into the world
/// in place of the true ones for the step's decisions (the signals, the planner, the
/// reference, the rollouts), [`Perception::restore`] puts the truth back before the world
/// steps; both only swap vectors.
#[derive(Debug)]
pub struct Perception {
    rng: ChaCha8Rng,
    position_m: f64,
    speed_mps: f64,
    /// The agents as predicted from what is seen: a constant-velocity or perturbed agent at
    /// constant velocity from its observed state, a route on its (known) route.
    agents: Vec<Agent>,
    /// The observed states (while perceived, the true ones).
    states: Vec<AgentState>,
    in_world: bool,
}

impl Perception {
    /// Draws this step's observation of every agent (three draws per agent, always) and puts
    /// it into `world`.
    pub fn perceive(&mut self, world: &mut World) {
        debug_assert!(!self.in_world, "perceive twice without restore");
        let t_s = world.time_s();
        for (i, truth) in world.agent_states.iter().enumerate() {
            // Uniform over the disc: the radius goes as the square root.
            let r_m = self.position_m * self.rng.random::<f64>().sqrt();
            let angle_rad = std::f64::consts::TAU * self.rng.random::<f64>();
            let dv_mps = self.speed_mps * (2.0 * self.rng.random::<f64>() - 1.0);
            let standing = truth.speed_mps == 0.0;
            let seen = AgentState {
                pose: Pose::new(
                    truth.pose.x_m + r_m * angle_rad.cos(),
                    truth.pose.y_m + r_m * angle_rad.sin(),
                    truth.pose.heading_rad,
                ),
                speed_mps: if standing {
                    0.0
                } else {
                    (truth.speed_mps + dv_mps).max(0.0)
                },
            };
            self.states[i] = seen;
            let perceived = &mut self.agents[i];
            if !matches!(perceived.motion, Motion::Route(_)) {
                // A script from t = 0 that is where it is seen now, at the speed seen.
                let v = seen.velocity_mps();
                perceived.motion = Motion::ConstantVelocity(AgentState {
                    pose: Pose::new(
                        seen.pose.x_m - v.x * t_s,
                        seen.pose.y_m - v.y * t_s,
                        seen.pose.heading_rad,
                    ),
                    speed_mps: seen.speed_mps,
                });
            }
        }
        std::mem::swap(&mut world.agents, &mut self.agents);
        std::mem::swap(&mut world.agent_states, &mut self.states);
        self.in_world = true;
    }

    /// Puts the true agents back into `world`.
    pub fn restore(&mut self, world: &mut World) {
        if self.in_world {
            std::mem::swap(&mut world.agents, &mut self.agents);
            std::mem::swap(&mut world.agent_states, &mut self.states);
            self.in_world = false;
        }
    }

    /// The last observation, after [`Perception::restore`].
    pub fn observed(&self) -> &[AgentState] {
        &self.states
    }
}

#[cfg(test)]
mod tests {
    use crate::scenario::{CODE_RANGE, CODE_SCHEMA, Scenario};

    #[test]
    fn noise_keys_are_checked_and_located_like_every_scenario_key() {
        let s = Scenario::parse("n.toml", "[noise]\nseed = 3\n").expect("valid");
        let noise = s.noise.expect("given");
        assert_eq!((noise.seed, noise.motion.change_interval_s), (3, 2.0));
        assert_eq!(noise.perception.position_m, 0.0);
        assert_eq!(Scenario::parse("n.toml", "").expect("valid").noise, None);

        let text = "[noise]\nseed = 9007199254740992\n[noise.perception]\nposition_m = -0.5\n\
                    [noise.motion]\nheading_jitter_deg = 60\nchange_interval_s = 0\n";
        let errors = Scenario::parse("n.toml", text).expect_err("invalid");
        let found: Vec<(usize, usize, &str)> = errors
            .iter()
            .map(|d| (d.line, d.column, d.message.as_str()))
            .collect();
        assert_eq!(
            found,
            [
                (2, 8, "`noise.seed`: 9007199254740992 is too large"),
                (4, 14, "`noise.perception.position_m`: -0.5 is out of range"),
                (
                    6,
                    22,
                    "`noise.motion.heading_jitter_deg`: 60 is out of range"
                ),
                (7, 21, "`noise.motion.change_interval_s`: 0 is out of range"),
            ],
            "{errors:#?}"
        );
        assert!(errors.iter().all(|d| d.code == CODE_RANGE));
        assert_eq!(errors[2].hint.as_deref(), Some("allowed: 0 ..= 45"));
        let errors =
            Scenario::parse("n.toml", "[noise]\nseed = -1\n").expect_err("a negative seed");
        assert_eq!((errors[0].code.as_str(), errors[0].line), (CODE_SCHEMA, 2));
        let errors =
            Scenario::parse("n.toml", "[noise.motion]\njitter = 1\n").expect_err("unknown key");
        assert!(
            errors[0].message.contains("jitter"),
            "{}",
            errors[0].message
        );
    }
}
