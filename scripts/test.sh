#!/usr/bin/env bash
# The tests, on a fresh machine: installs what they need beyond the Rust toolchain
# (scripts/setup.sh: rustfmt, clippy, Chromium for the dashboard's browser test, curl for the
# API examples, PostgreSQL and Slurm, the deploy files' validators), starts PostgreSQL and
# Slurm (scripts/services.sh), then runs every test of the workspace. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
# PostgreSQL and a one-node Slurm on this machine (loopback), for the replicas' and the
# cluster's tests; stopped when the tests end. Without them those tests say "skipped".
if services=$(bash scripts/services.sh start); then
  eval "$services"
  trap 'bash scripts/services.sh stop' EXIT
else
  echo "test.sh: PostgreSQL or Slurm did not start; the tests that need them say skipped" >&2
fi
cargo test --locked "$@"
