//! The sweep on a real Slurm (docs/sweeps.md): a one-node cluster on this machine
//! (`bash scripts/services.sh start`: munge, slurmctld, slurmd, a `slurm.conf` from
//! `slurmd -C`) runs `deploy/slurm/sweep.sbatch` as an array of 8 tasks and `merge.sbatch`
//! after it, submitted with the docs' own commands; one task is cancelled mid-shard and
//! requeued, again with the docs' commands, and resumes its shard without running its
//! finished runs again; the merged rows are the rows of the whole sweep run on one machine.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use crate::support::{fenced_blocks, read, repo, skipped};
use crate::sweeps::{content, sweep_dir};

/// 32 short runs: 4 per shard of 8.
const SWEEP: &str = "scenario = \"scenario.toml\"\nrepetitions = 2\n\
    [grid]\n\"driver.threshold\" = [0.5, 0.6, 0.7, 0.8]\n\"agents.c1.speed_kmh\" = [4, 5, 7, 9]\n";
const TASKS: usize = 8;
const RUNS_PER_SHARD: usize = 4;

/// Whether a Slurm cluster answers and has a node that takes jobs.
fn slurm_is_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mix", "alloc"].contains(&l.trim()))
        })
}

/// `bash -c SCRIPT` in `dir` (the submit directory), its stdout; fails the test on an error.
fn sh(dir: &Path, script: &str, env: &[(&str, &str)]) -> String {
    let out = Command::new("bash")
        .args(["-euo", "pipefail", "-c", script])
        .current_dir(dir)
        // sweep-shard.sh finds the binary here; sbatch hands the environment to the job.
        .env("REASONABLE_BIN", env!("CARGO_BIN_EXE_reasonable"))
        .envs(env.iter().copied())
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "`{script}`: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `scontrol show job ID`'s `JobState=` (for an array task, `ID_K`).
fn job_state(dir: &Path, id: &str) -> String {
    let out = sh(dir, &format!("scontrol show job {id}"), &[]);
    out.split_whitespace()
        .find_map(|w| w.strip_prefix("JobState="))
        .unwrap_or("UNKNOWN")
        .to_owned()
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .map(|t| t.lines().map(str::to_owned).collect())
        .unwrap_or_default()
}

/// The docs' `sh slurm` blocks: the submission, then the cancel and requeue.
fn slurm_blocks() -> (String, String) {
    let doc = read("docs/sweeps.md");
    let blocks: Vec<String> = fenced_blocks(&doc)
        .into_iter()
        .filter(|(info, ..)| info == "sh slurm")
        .map(|(_, _, body)| body)
        .collect();
    assert_eq!(
        blocks.len(),
        2,
        "docs/sweeps.md: the submission and the requeue"
    );
    (blocks[0].clone(), blocks[1].clone())
}

#[test]
fn a_slurm_array_and_its_merge_give_the_whole_sweeps_rows_and_a_requeued_task_resumes() {
    let test = "slurm";
    if !slurm_is_up() {
        skipped(
            test,
            "no Slurm cluster answers (`bash scripts/services.sh start` starts one)",
        );
        return;
    }
    let (submit, requeue) = slurm_blocks();
    let dir = sweep_dir();
    let p = dir.path();
    std::fs::write(p.join("sweep.toml"), SWEEP).unwrap();
    // The submit directory holds deploy/ and the sweep, as the repository's root does.
    std::os::unix::fs::symlink(repo().join("deploy"), p.join("deploy")).unwrap();

    // The docs' submission, for this sweep and 8 tasks.
    let submit = submit
        .replace("--array=0-15", &format!("--array=0-{}", TASKS - 1))
        .replace("sweeps/paper_1000.toml", "sweep.toml")
        .replace("out/paper_1000", "out/sweep");
    let ids = sh(p, &format!("{submit}\necho \"$jobid $mergeid\""), &[]);
    let (jobid, mergeid) = ids.trim().split_once(' ').expect("two job ids");
    let started = Instant::now();

    // A task running with some of its runs done, not all: cancelled, then requeued.
    let (task, before) = loop {
        assert!(
            started.elapsed() < Duration::from_secs(240),
            "no task was seen mid-shard"
        );
        let mid = (0..TASKS).find_map(|t| {
            let rows = lines(&p.join(format!("out/sweep/shard-{}-of-{TASKS}/rows.jsonl", t + 1)));
            (!rows.is_empty() && rows.len() < RUNS_PER_SHARD).then_some((t, rows))
        });
        if let Some(found) = mid {
            break found;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let requeue = requeue
        .replace("_3", &format!("_{task}"))
        .replace("0 15", &format!("0 {}", TASKS - 1));
    sh(p, &requeue, &[("jobid", jobid), ("mergeid", mergeid)]);
    let rows_path = p.join(format!(
        "out/sweep/shard-{}-of-{TASKS}/rows.jsonl",
        task + 1
    ));

    // The merge runs once every task has succeeded.
    loop {
        let state = job_state(p, mergeid);
        if state == "COMPLETED" {
            break;
        }
        assert!(
            !["FAILED", "CANCELLED", "TIMEOUT", "OUT_OF_MEMORY"].contains(&state.as_str()),
            "the merge job {mergeid} is {state}: {}",
            sh(
                p,
                &format!("scontrol show job {mergeid}; cat slurm-*.out || true"),
                &[]
            )
        );
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "the array and its merge did not end within 10 min: {}",
            sh(p, "squeue", &[])
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    eprintln!(
        "slurm: {TASKS} tasks, a cancel and requeue of task {task}, and the merge in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(job_state(p, &format!("{jobid}_{task}")), "COMPLETED");
    let restarts = sh(p, &format!("scontrol show job {jobid}_{task}"), &[]);
    assert!(restarts.contains("Restarts=1"), "{restarts}");

    // The requeued task kept the rows it had finished (each line holds its run's wall time,
    // so a run done again would differ) and ran each of its shard's runs once.
    let after = lines(&rows_path);
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "finished rows kept as they were"
    );
    assert_eq!(after.len(), RUNS_PER_SHARD, "each run of the shard once");

    let merged = content(&std::fs::read_to_string(p.join("out/sweep/merged/runs.csv")).unwrap());
    assert_eq!(
        merged.len(),
        TASKS * RUNS_PER_SHARD + 1,
        "a header and every run"
    );
    let whole = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["sweep", "sweep.toml", "--out", "whole", "--quiet"])
        .current_dir(p)
        .output()
        .unwrap();
    assert!(whole.status.success());
    let whole = content(&std::fs::read_to_string(p.join("whole/runs.csv")).unwrap());
    assert_eq!(merged, whole, "the merged rows are the whole sweep's");
}
