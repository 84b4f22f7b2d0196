//! A sweep file (TOML) and the runs it stands for: a grid, a seeded random design (uniform or
//! Latin hypercube), repetitions, the baseline/supervised pair; docs/sweeps.md.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use reasonable_episode::overrides::Override;
use serde::{Deserialize, Serialize};

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// The scenario, relative to the sweep file; default the paper's experiment.
    scenario: Option<PathBuf>,
    /// Stakeholder files or directories instead of the scenario's, relative to the file.
    #[serde(default)]
    stakeholders: Vec<PathBuf>,
    /// `supervised`, `baseline`, or both (the pair, in the order given).
    #[serde(default = "default_modes")]
    modes: Vec<ModeName>,
    /// Runs per point and mode.
    #[serde(default = "one")]
    repetitions: u64,
    /// Seeds the random design; repetition `r` is recorded with seed `seed + r`.
    #[serde(default = "one")]
    seed: u64,
    /// Overrides for every run.
    #[serde(default)]
    set: BTreeMap<String, toml::Value>,
    /// Each key's values; the runs take every combination.
    #[serde(default)]
    grid: toml::Table,
    random: Option<RandomDesign>,
}

fn default_modes() -> Vec<ModeName> {
    vec![ModeName::Supervised]
}

fn one() -> u64 {
    1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ModeName {
    Supervised,
    Baseline,
}

impl ModeName {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            ModeName::Supervised => "supervised",
            ModeName::Baseline => "baseline",
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomDesign {
    method: Method,
    samples: u64,
    /// Each key's range: `{ min = 5, max = 15, unit = "s" }`.
    keys: BTreeMap<String, Range>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Method {
    Uniform,
    LatinHypercube,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Range {
    min: f64,
    max: f64,
    /// Written after the number in the override (`8.3 s`); none: the key's own unit.
    #[serde(default)]
    unit: String,
}

/// A swept value: what the run's override says and the table records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub(crate) enum InputValue {
    Number(f64),
    Bool(bool),
    Text(String),
}

impl InputValue {
    fn from_toml(v: &toml::Value) -> Option<InputValue> {
        Some(match v {
            toml::Value::Float(f) => InputValue::Number(*f),
            toml::Value::Integer(i) => InputValue::Number(*i as f64),
            toml::Value::Boolean(b) => InputValue::Bool(*b),
            toml::Value::String(s) => InputValue::Text(s.clone()),
            _ => return None,
        })
    }

    fn override_text(&self, unit: &str) -> String {
        let text = match self {
            InputValue::Number(f) => format!("{f}"),
            InputValue::Bool(b) => b.to_string(),
            InputValue::Text(s) => s.clone(),
        };
        if unit.is_empty() {
            text
        } else {
            format!("{text} {unit}")
        }
    }
}

/// One run of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct RunSpec {
    /// Its number in the whole design (0-based): the row order, the shard it belongs to.
    pub run: u64,
    pub point: u64,
    pub mode: ModeName,
    pub repetition: u64,
    pub seed: u64,
    /// The swept keys' values at the point, in the design's key order.
    pub inputs: Vec<(String, InputValue)>,
    /// Everything the run sets: `set`, then the point's values (`KEY=VALUE` texts).
    pub overrides: Vec<(String, String)>,
}

impl RunSpec {
    /// The overrides, each its own source for diagnostics: `point 3 #2`.
    pub(crate) fn overrides(&self) -> Vec<Override> {
        self.overrides
            .iter()
            .enumerate()
            .map(|(i, (k, v))| Override::new(&format!("point {} #{}", self.point, i + 1), k, v))
            .collect()
    }
}

/// The sweep, expanded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Design {
    /// The scenario and stakeholder paths, resolved against the sweep file's directory.
    pub scenario: Option<PathBuf>,
    pub stakeholders: Vec<PathBuf>,
    /// The swept keys, in column order.
    pub keys: Vec<String>,
    pub runs: Vec<RunSpec>,
}

/// The most runs a sweep may expand to.
const MAX_RUNS: u64 = 10_000_000;

impl Design {
    pub(crate) fn parse(path: &Path, text: &str) -> Result<Design, String> {
        let name = path.display();
        let file: SweepFile = toml::from_str(text).map_err(|e| format!("`{name}`: {e}"))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let mut errors = Vec::new();
        if file.modes.is_empty() {
            errors.push("`modes` is empty: give `supervised`, `baseline` or both".to_owned());
        }
        if file.repetitions == 0 {
            errors.push("`repetitions` must be at least 1".to_owned());
        }
        let mut keys = Vec::new();
        // Each grid key's values.
        let mut axes: Vec<Vec<InputValue>> = Vec::new();
        for (key, values) in &file.grid {
            let list = match values {
                toml::Value::Array(a) => a.clone(),
                one => vec![one.clone()],
            };
            let parsed: Option<Vec<InputValue>> = list.iter().map(InputValue::from_toml).collect();
            match parsed {
                Some(p) if !p.is_empty() => {
                    keys.push(key.clone());
                    axes.push(p);
                }
                _ => errors.push(format!(
                    "`grid.\"{key}\"`: give a list of numbers, `true`/`false` or strings"
                )),
            }
        }
        let mut units = vec![String::new(); keys.len()];
        let mut samples: Vec<Vec<InputValue>> = Vec::new();
        if let Some(r) = &file.random {
            if r.samples == 0 {
                errors.push("`random.samples` must be at least 1".to_owned());
            }
            if r.keys.is_empty() {
                errors.push("`random.keys` is empty".to_owned());
            }
            for (key, range) in &r.keys {
                if keys.contains(key) {
                    errors.push(format!("`{key}` is both in `grid` and in `random.keys`"));
                }
                if !(range.min.is_finite() && range.max.is_finite() && range.min <= range.max) {
                    errors.push(format!(
                        "`random.keys.\"{key}\"`: min and max must be finite, min <= max"
                    ));
                }
            }
            samples = sample(r, file.seed);
            for (key, range) in &r.keys {
                keys.push(key.clone());
                units.push(range.unit.clone());
            }
        }
        let fixed: Vec<(String, String)> = file
            .set
            .iter()
            .filter_map(|(k, v)| match InputValue::from_toml(v) {
                Some(i) => Some((k.clone(), i.override_text(""))),
                None => {
                    errors.push(format!(
                        "`set.\"{k}\"`: give a number, true/false or a string"
                    ));
                    None
                }
            })
            .collect();
        let grid_points = axes.iter().map(|a| a.len() as u64).product::<u64>();
        let random_points = if file.random.is_some() {
            samples.len() as u64
        } else {
            1
        };
        let total = grid_points
            .saturating_mul(random_points)
            .saturating_mul(file.modes.len() as u64)
            .saturating_mul(file.repetitions);
        if total > MAX_RUNS {
            errors.push(format!("the design has {total} runs, more than {MAX_RUNS}"));
        }
        if !errors.is_empty() {
            return Err(format!("`{name}`:\n  {}", errors.join("\n  ")));
        }
        let mut runs = Vec::new();
        let mut point = 0;
        for g in 0..grid_points {
            // The grid's combination g, the last key varying fastest.
            let mut rest = g;
            let mut values = vec![InputValue::Number(0.0); axes.len()];
            for (i, axis) in axes.iter().enumerate().rev() {
                let n = axis.len() as u64;
                values[i] = axis[(rest % n) as usize].clone();
                rest /= n;
            }
            for s in 0..random_points {
                let mut all = values.clone();
                if let Some(sample) = samples.get(s as usize) {
                    all.extend(sample.iter().cloned());
                }
                let inputs: Vec<(String, InputValue)> = keys.iter().cloned().zip(all).collect();
                let mut overrides = fixed.clone();
                overrides.extend(
                    inputs
                        .iter()
                        .zip(&units)
                        .map(|((k, v), u)| (k.clone(), v.override_text(u))),
                );
                for &mode in &file.modes {
                    for repetition in 0..file.repetitions {
                        runs.push(RunSpec {
                            run: runs.len() as u64,
                            point,
                            mode,
                            repetition,
                            seed: file.seed.wrapping_add(repetition),
                            inputs: inputs.clone(),
                            overrides: overrides.clone(),
                        });
                    }
                }
                point += 1;
            }
        }
        Ok(Design {
            scenario: file.scenario.map(|p| dir.join(p)),
            stakeholders: file.stakeholders.iter().map(|p| dir.join(p)).collect(),
            keys,
            runs,
        })
    }
}

/// The random design's points, each key's values in the order of `keys`.
fn sample(r: &RandomDesign, seed: u64) -> Vec<Vec<InputValue>> {
    let mut rng = SplitMix64(seed);
    let n = r.samples as usize;
    let ranges: Vec<&Range> = r.keys.values().collect();
    let mut points = vec![Vec::with_capacity(ranges.len()); n];
    for range in ranges {
        let span = range.max - range.min;
        match r.method {
            Method::Uniform => {
                for p in &mut points {
                    p.push(InputValue::Number(range.min + rng.unit() * span));
                }
            }
            Method::LatinHypercube => {
                // One sample in each of n equal strata, the strata shuffled per key.
                let mut strata: Vec<usize> = (0..n).collect();
                for i in (1..n).rev() {
                    let j = (rng.next() % (i as u64 + 1)) as usize;
                    strata.swap(i, j);
                }
                for (p, stratum) in points.iter_mut().zip(strata) {
                    let u = (stratum as f64 + rng.unit()) / n as f64;
                    p.push(InputValue::Number(range.min + u * span));
                }
            }
        }
    }
    points
}

/// SplitMix64 (Steele, Lea and Flood 2014): small, fast and the same on every platform, so a
/// seed gives the same design everywhere.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design(text: &str) -> Design {
        Design::parse(Path::new("sweeps/s.toml"), text).expect("valid sweep")
    }

    #[test]
    fn a_grid_is_every_combination_with_modes_and_repetitions_innermost() {
        let d = design(
            "modes = [\"baseline\", \"supervised\"]\nrepetitions = 2\n[set]\n\"time.limit_s\" = 30\n\
             [grid]\n\"driver.threshold\" = [0.6, 0.7]\n\"agents.c1.speed_kmh\" = [3, 5, 7]\n",
        );
        assert_eq!(d.runs.len(), 2 * 3 * 2 * 2);
        // BTreeMap order: the keys sorted.
        assert_eq!(d.keys, ["agents.c1.speed_kmh", "driver.threshold"]);
        let r = &d.runs[5];
        assert_eq!(
            (r.point, r.mode, r.repetition, r.seed),
            (1, ModeName::Baseline, 1, 2)
        );
        assert_eq!(
            r.overrides,
            [
                ("time.limit_s".to_owned(), "30".to_owned()),
                ("agents.c1.speed_kmh".to_owned(), "3".to_owned()),
                ("driver.threshold".to_owned(), "0.7".to_owned()),
            ]
        );
        assert!(d.runs.iter().enumerate().all(|(i, r)| r.run == i as u64));
    }

    #[test]
    fn a_latin_hypercube_puts_one_sample_in_each_stratum_and_repeats_with_its_seed() {
        let text = "[random]\nmethod = \"latin_hypercube\"\nsamples = 10\n[random.keys]\n\
                    \"driver.t_th\" = { min = 5, max = 15, unit = \"s\" }\n\
                    \"cyclist.threshold\" = { min = 0.5, max = 0.9 }\n";
        let d = design(text);
        assert_eq!(d.runs.len(), 10);
        for (k, (min, max)) in [(0, (0.5, 0.9)), (1, (5.0, 15.0))] {
            let mut strata: Vec<usize> = d
                .runs
                .iter()
                .map(|r| match r.inputs[k].1 {
                    InputValue::Number(v) => ((v - min) / (max - min) * 10.0) as usize,
                    _ => usize::MAX,
                })
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..10).collect::<Vec<_>>(), "key {k}");
        }
        assert!(d.runs[0].overrides[1].1.ends_with(" s"));
        assert_eq!(design(text), d);
        let other = design(&format!("seed = 2\n{text}"));
        assert_ne!(other.runs[0].inputs, d.runs[0].inputs);
    }

    #[test]
    fn problems_are_listed_together() {
        let e = Design::parse(
            Path::new("s.toml"),
            "modes = []\nrepetitions = 0\n[grid]\n\"a.b\" = []\n",
        )
        .expect_err("invalid");
        assert_eq!(e.lines().count(), 4, "{e}");
    }
}
