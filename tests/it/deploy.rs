//! The cluster files of `deploy/` (docs/sweeps.md): the Slurm batch scripts and the
//! Kubernetes Jobs run here as their engine would run them (the engine's task index in the
//! environment, a shell, the real binary), and their shards merge to the rows of the sweep run
//! whole. Kubernetes itself cannot run here, what it is given can; a real Slurm runs them in
//! `tests/it/slurm.rs`.

use std::path::Path;
use std::process::Command;

use crate::support::{fenced_blocks, read};
use crate::sweeps::{content, sweep_dir};

/// Runs `bash SCRIPT ARGS` in `dir` with the engine's variables, the binary as `REASONABLE_BIN`.
fn engine_runs(dir: &Path, script: &str, args: &[&str], env: &[(&str, String)]) -> String {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("bash")
        .arg(repo.join(script))
        .args(args)
        .current_dir(dir)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .env("REASONABLE_BIN", env!("CARGO_BIN_EXE_reasonable"))
        // Submitted from the repository's root, run in the sweep's directory (`--chdir`).
        .env("SLURM_SUBMIT_DIR", repo)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "{script} {args:?} {env:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn whole_sweep(dir: &Path) -> Vec<String> {
    let out = Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .args(["sweep", "sweep.toml", "--out", "whole", "--quiet"])
        .current_dir(dir)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    content(&std::fs::read_to_string(dir.join("whole/runs.csv")).expect("csv"))
}

#[test]
fn a_slurm_job_array_and_its_merge_give_the_rows_of_the_whole_sweep() {
    let dir = sweep_dir();
    let p = dir.path();
    // `--array=1-3`: the task ids need not start at 0.
    for id in [3, 1, 2] {
        engine_runs(
            p,
            "deploy/slurm/sweep.sbatch",
            &["sweep.toml", "out"],
            &[
                ("SLURM_ARRAY_TASK_ID", id.to_string()),
                ("SLURM_ARRAY_TASK_MIN", "1".to_owned()),
                ("SLURM_ARRAY_TASK_COUNT", "3".to_owned()),
                ("SLURM_CPUS_PER_TASK", "1".to_owned()),
            ],
        );
        assert!(p.join(format!("out/shard-{id}-of-3/runs.csv")).is_file());
    }
    engine_runs(p, "deploy/slurm/merge.sbatch", &["out"], &[]);
    let merged = content(&std::fs::read_to_string(p.join("out/merged/runs.csv")).expect("csv"));
    assert_eq!(merged.len(), 9, "a header and 8 runs");
    assert_eq!(merged, whole_sweep(p));
    // The batch script asks for the cores the shard runs on.
    assert!(read("deploy/slurm/sweep.sbatch").contains("#SBATCH --cpus-per-task=2"));
}

#[test]
fn a_kubernetes_indexed_job_runs_the_script_its_image_holds_and_merges() {
    let job = read("deploy/k8s/sweep-job.yaml");
    let field = |name: &str| -> String {
        let line = job
            .lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("{name} in the Job"));
        line.split_once(':').expect("a field").1.trim().to_owned()
    };
    assert_eq!(field("completionMode:"), "Indexed");
    let completions: u32 = field("completions:").parse().expect("a number");
    // SHARDS must be the number of completions, or shards would be missed or repeated.
    let shards_line = job
        .lines()
        .skip_while(|l| !l.contains("name: SHARDS"))
        .nth(1)
        .expect("SHARDS's value");
    assert_eq!(
        shards_line.trim(),
        format!("value: \"{completions}\""),
        "SHARDS = completions"
    );
    // The Job runs the script from the image's working directory, where the Dockerfile puts it.
    assert!(job.contains(r#"command: ["bash", "deploy/sweep-shard.sh", "sweeps/paper_1000.toml", "/data/paper_1000"]"#));
    let docker = read("Dockerfile");
    for line in [
        "WORKDIR /opt/reasonable",
        "COPY deploy deploy",
        "COPY sweeps sweeps",
    ] {
        assert!(
            docker.contains(line),
            "the image holds what the Job runs: {line}"
        );
    }
    assert!(job.contains("workingDir: /opt/reasonable"));

    // What each pod does, with a smaller design: 3 completions, indices 0..3.
    let dir = sweep_dir();
    let p = dir.path();
    for index in [2, 0, 1] {
        engine_runs(
            p,
            "deploy/sweep-shard.sh",
            &["sweep.toml", "data"],
            &[
                ("JOB_COMPLETION_INDEX", index.to_string()),
                ("SHARDS", "3".to_owned()),
                ("JOBS", "1".to_owned()),
            ],
        );
    }
    assert!(
        read("deploy/k8s/merge-job.yaml")
            .contains(r#"command: ["bash", "deploy/sweep-merge.sh", "/data/paper_1000"]"#)
    );
    engine_runs(p, "deploy/sweep-merge.sh", &["data"], &[]);
    let merged = content(&std::fs::read_to_string(p.join("data/merged/runs.csv")).expect("csv"));
    assert_eq!(merged, whole_sweep(p));
}

#[test]
fn the_shard_script_refuses_what_no_engine_gave_and_an_index_beyond_the_shards() {
    let dir = tempfile::tempdir().expect("tmp");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = |env: &[(&str, &str)]| {
        Command::new("bash")
            .arg(repo.join("deploy/sweep-shard.sh"))
            .args(["sweep.toml", "out"])
            .current_dir(dir.path())
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX")
            .envs(env.iter().copied())
            .output()
            .expect("bash runs")
    };
    let none = run(&[]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("neither SLURM_ARRAY_TASK_ID"));
    let beyond = run(&[("JOB_COMPLETION_INDEX", "3"), ("SHARDS", "3")]);
    assert_eq!(beyond.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&beyond.stderr).contains("shard 4 of 3 is out of range"));
    let empty = Command::new("bash")
        .arg(repo.join("deploy/sweep-merge.sh"))
        .arg("nothing")
        .current_dir(dir.path())
        .output()
        .expect("bash runs");
    assert_eq!(empty.status.code(), Some(2));
    assert!(!dir.path().join("out").exists(), "nothing ran");
}

#[test]
fn the_docs_cluster_commands_are_the_ones_the_deploy_files_give() {
    let doc = read("docs/sweeps.md");
    let blocks: Vec<String> = fenced_blocks(&doc)
        .into_iter()
        .filter(|(info, _, _)| info == "sh cluster" || info == "sh slurm")
        .map(|(_, _, body)| body)
        .collect();
    assert_eq!(
        blocks.len(),
        3,
        "the Slurm blocks (tests/it/slurm.rs runs them) and the Kubernetes one"
    );
    // Every line is in the header of the file it uses, as a comment (`#   command`).
    let headers = [
        read("deploy/slurm/sweep.sbatch"),
        read("deploy/k8s/sweep-job.yaml"),
        read("Dockerfile"),
    ];
    for line in blocks.iter().flat_map(|b| b.lines()) {
        assert!(
            headers.iter().any(|h| h
                .lines()
                .any(|l| l.trim_start_matches('#').trim() == line.trim())),
            "docs/sweeps.md: `{line}` is not in the deploy files' headers"
        );
    }
    for file in ["deploy/slurm/merge.sbatch", "deploy/k8s/merge-job.yaml"] {
        assert!(doc.contains(file), "docs/sweeps.md names {file}");
        read(file);
    }
}

/// Runs a validator from `.venv-tools` (scripts/setup.sh) on `files`: (passed, its output).
fn validate(tool: &Path, args: &[&str], files: &[&Path]) -> (bool, String) {
    let out = Command::new(tool)
        .args(args)
        .args(files)
        .output()
        .expect("the validator runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// No Kubernetes and no container engine run here (docs/deploy.md): the manifests are checked
/// against the Kubernetes API's schema (kubernetes-validate, strict: an unknown field fails),
/// and the compose file against the Compose specification's schema (check-jsonschema); a
/// broken copy of each must fail, so that the checks can fail.
#[test]
fn the_kubernetes_manifests_and_the_compose_file_match_their_schemas() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let install = "run `bash scripts/setup.sh`, which installs it in .venv-tools";
    let (Some(kube), Some(compose)) = (
        crate::support::external_tool(
            "deploy schemas",
            &[repo
                .join(".venv-tools/bin/kubernetes-validate")
                .to_str()
                .unwrap()],
            install,
        ),
        crate::support::external_tool(
            "deploy schemas",
            &[repo
                .join(".venv-tools/bin/check-jsonschema")
                .to_str()
                .unwrap()],
            install,
        ),
    ) else {
        return;
    };
    let manifests: Vec<_> = ["sweep-job.yaml", "merge-job.yaml", "service.yaml"]
        .iter()
        .map(|f| repo.join("deploy/k8s").join(f))
        .collect();
    let refs: Vec<&Path> = manifests.iter().map(|p| p.as_path()).collect();
    let kube_args = ["--strict", "-k", "1.30.0"];
    let (ok, out) = validate(&kube, &kube_args, &refs);
    assert!(ok, "{out}");
    for kind in [
        "job/reasonable-sweep",
        "deployment/reasonable",
        "service/reasonable",
        "secret/reasonable-postgres",
    ] {
        assert!(
            out.contains(&format!("passed for resource {kind}")),
            "{kind}: {out}"
        );
    }
    let compose_file = repo.join("deploy/compose/compose.yaml");
    let compose_args = ["--builtin-schema", "vendor.compose-spec"];
    let (ok, out) = validate(&compose, &compose_args, &[&compose_file]);
    assert!(ok, "{out}");

    // The same checks refuse a misspelt field.
    let dir = tempfile::tempdir().unwrap();
    let bad_kube = dir.path().join("service.yaml");
    std::fs::write(
        &bad_kube,
        // A field no schema requires: a misspelt required one fails as missing instead.
        read("deploy/k8s/service.yaml").replace(
            "terminationGracePeriodSeconds:",
            "terminationGracePeriodSecond:",
        ),
    )
    .unwrap();
    let (ok, out) = validate(&kube, &kube_args, &[&bad_kube]);
    assert!(
        !ok && out.contains("'terminationGracePeriodSecond' was unexpected"),
        "{out}"
    );
    let bad_compose = dir.path().join("compose.yaml");
    std::fs::write(
        &bad_compose,
        read("deploy/compose/compose.yaml").replace("    image: postgres", "    imagee: postgres"),
    )
    .unwrap();
    let (ok, out) = validate(&compose, &compose_args, &[&bad_compose]);
    assert!(!ok && out.contains("imagee"), "{out}");
}

#[test]
fn the_deploy_docs_commands_are_the_ones_the_deploy_files_give() {
    let doc = read("docs/deploy.md");
    let blocks: Vec<(String, String)> = fenced_blocks(&doc)
        .into_iter()
        .filter(|(info, _, _)| info == "sh compose" || info == "sh kubernetes")
        .map(|(info, _, body)| (info, body))
        .collect();
    assert_eq!(blocks.len(), 2, "the compose and the Kubernetes blocks");
    for (info, body) in &blocks {
        let header = if info == "sh compose" {
            read("deploy/compose/compose.yaml")
        } else {
            read("deploy/k8s/service.yaml")
        };
        for line in body.lines() {
            assert!(
                header
                    .lines()
                    .any(|l| l.trim_start_matches('#').trim() == line.trim()),
                "docs/deploy.md: `{line}` is not in the header of its file"
            );
        }
    }
    for file in [
        "deploy/compose/nginx.conf",
        "deploy/k8s/service.yaml",
        "deploy/compose/compose.yaml",
    ] {
        read(file);
    }
}
