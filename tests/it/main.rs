//! The integration tests, in one crate (one binary to link, as large Rust projects do): the
//! language, the closed loop against the paper, the planner and the tracker, the command
//! line, the HTTP contract on a real socket, the server process, the dashboard in a real
//! browser, and every example of the docs.
//!
//! Chromium and curl come from `bash scripts/setup.sh`. Without them, the tests that need
//! them say "skipped" and pass; `.ci/run` sets `REASONABLE_REQUIRE_TOOLS=1`, under which a
//! missing tool fails them.
#![allow(clippy::unwrap_used)]

mod episodes;
mod support;

mod agents_that_step;
mod api_access;
mod api_analysis;
mod api_docs;
mod api_errors;
mod api_load;
mod api_openapi;
mod api_overrides;
mod api_runs;
mod cli_run;
mod closed_loop;
mod dashboard_browser;
mod dashboard_page;
mod decisions;
mod deploy;
mod docs_examples;
mod dsl_cli;
mod dsl_docs;
mod dsl_errors;
mod dsl_paper;
mod dsl_props;
mod figures;
mod format_roundtrip;
mod layers;
mod mpc_closed_loop;
mod mpc_fallback;
mod noise;
mod plan_astar;
mod replicas;
mod scenarios;
mod serve_hardening;
mod serve_limits;
mod serve_load;
mod serve_process;
mod slurm;
mod store_fixture;
mod sweeps;
mod sweeps_docs;
