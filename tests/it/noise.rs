//! Stochastic runs (`[noise]`): off by default and then today's bytes, the same seed the
//! same bytes and another seed other ones, observations within their bound of the truth, the
//! true motion within its bounds and on the road, and the paper's experiment under both
//! policies across seeds.

use crate::episodes::{paper_program, run};
use reasonable_episode::episode::Episode;
use reasonable_episode::scenario::Scenario;
use reasonable_sim::agent::AgentState;
use reasonable_supervisor::Mode;

/// The paper's experiment (every key defaulted) with perception noise of 0.3 m and 2 km/h
/// and a cyclist whose speed changes by up to 2 km/h and heading by up to 5 degrees about
/// every 2 s.
fn noisy(seed: u64) -> String {
    format!(
        "[noise]\nseed = {seed}\n[noise.perception]\nposition_m = 0.3\nspeed_kmh = 2.0\n\
         [noise.motion]\nspeed_change_kmh = 2.0\nheading_jitter_deg = 5.0\n\
         change_interval_s = 2.0\n"
    )
}

/// Every step and replan, as text that keeps NaN (records carry it where a value is absent).
fn bytes(r: &crate::episodes::Run) -> String {
    format!("{:?}\n{:?}", r.steps, r.replans)
}

#[test]
fn without_noise_or_with_zero_bounds_the_run_is_todays() {
    let plain = run("plain.toml", "", paper_program(), Mode::Supervised);
    let zero = run(
        "zero.toml",
        "[noise]\nseed = 9\n",
        paper_program(),
        Mode::Supervised,
    );
    assert_eq!(bytes(&plain), bytes(&zero));
    assert_eq!(plain.summary.noise_seed, None);
    assert_eq!(zero.summary.noise_seed, Some(9));
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_other_ones() {
    let a = run("a.toml", &noisy(7), paper_program(), Mode::Supervised);
    let b = run("b.toml", &noisy(7), paper_program(), Mode::Supervised);
    let c = run("c.toml", &noisy(8), paper_program(), Mode::Supervised);
    assert_eq!(bytes(&a), bytes(&b));
    assert_ne!(bytes(&a), bytes(&c));
    assert_eq!(
        (a.summary.noise_seed, c.summary.noise_seed),
        (Some(7), Some(8))
    );
    // The true cyclist moved differently (not only the observations).
    let cyclist_y = |r: &crate::episodes::Run| r.steps[100].agents[0].y_m;
    assert_ne!(cyclist_y(&a), cyclist_y(&c));
}

#[test]
fn observations_stay_within_their_bound_and_the_true_motion_within_its_own() {
    let scenario = Scenario::parse("noisy.toml", &noisy(3)).expect("valid");
    let mut episode =
        Episode::new(scenario, Some(paper_program()), Mode::Supervised).expect("valid");
    let declared_mps: f64 = 5.0 / 3.6;
    let (position_m, speed_mps, change_mps) = (0.3, 2.0 / 3.6, 2.0 / 3.6);
    let (mut largest_error_m, mut steps) = (0.0_f64, 0);
    let (mut slowest_mps, mut fastest_mps) = (f64::INFINITY, 0.0_f64);
    let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
    loop {
        let truth: Vec<AgentState> = episode.world().agent_states.clone();
        let Some(outcome) = episode.step() else { break };
        let seen = episode
            .observed_agents()
            .expect("a run with perception noise");
        for (t, s) in truth.iter().zip(seen) {
            let error_m = (s.pose.x_m - t.pose.x_m).hypot(s.pose.y_m - t.pose.y_m);
            assert!(error_m <= position_m + 1e-12, "{error_m} m at step {steps}");
            largest_error_m = largest_error_m.max(error_m);
            assert!(
                (s.speed_mps - t.speed_mps).abs() <= speed_mps + 1e-12 && s.speed_mps >= 0.0,
                "seen {} m/s, true {} m/s",
                s.speed_mps,
                t.speed_mps
            );
            // The true speed within ±2 km/h of the declared 5 km/h.
            assert!(
                (t.speed_mps - declared_mps).abs() <= change_mps + 1e-9,
                "true speed {} m/s",
                t.speed_mps
            );
            slowest_mps = slowest_mps.min(t.speed_mps);
            fastest_mps = fastest_mps.max(t.speed_mps);
        }
        // The cyclist's body stays in its lane (x in [0, 4] m on the paper's road).
        for corner in episode.world().agent_corners(0) {
            assert!(
                (0.0..=4.0).contains(&corner.x),
                "corner at x = {}",
                corner.x
            );
            xs = (xs.0.min(corner.x), xs.1.max(corner.x));
        }
        steps += 1;
        if outcome.end.is_some() {
            break;
        }
    }
    assert!(steps > 100, "{steps} steps");
    // The bounds are used, not only respected: errors up to near 0.3 m, speeds spread out.
    assert!(largest_error_m > 0.25, "largest error {largest_error_m} m");
    assert!(
        fastest_mps - slowest_mps > 0.5 * change_mps,
        "{slowest_mps} ..= {fastest_mps} m/s"
    );
    // The heading changed too: the body moved sideways from its 1.775 ..= 2.225 m.
    assert!(xs.0 < 1.7 || xs.1 > 2.3, "body between x = {xs:?}");
}

/// A finding, not a hope: under the paper's policy the supervised paper run with noise
/// neither collides nor leaves the road, across 20 seeds.
#[test]
fn the_paper_run_with_noise_never_collides_across_20_seeds_under_either_policy() {
    for policy in ["paper", "reasons"] {
        let mut goals = 0;
        let mut least_clearance_m = f64::INFINITY;
        for seed in 0..20 {
            let text = format!(
                "{}[supervision.decision]\npolicy = \"{policy}\"\n",
                noisy(seed)
            );
            let r = run("noisy.toml", &text, paper_program(), Mode::Supervised);
            let s = &r.summary;
            assert!(!s.collision, "{policy}, seed {seed}: {s:?}");
            assert!(!s.off_road, "{policy}, seed {seed}: off road");
            goals += usize::from(s.reached_goal);
            least_clearance_m =
                least_clearance_m.min(s.agents[0].min_clearance_m.expect("measured"));
        }
        eprintln!(
            "noise, {policy} policy: 20 seeds, {goals} reached the goal, least body clearance {least_clearance_m:.3} m"
        );
        assert!(least_clearance_m > 0.0);
    }
}
