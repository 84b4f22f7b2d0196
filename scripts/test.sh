#!/usr/bin/env bash
# The tests, on a fresh machine: installs what they need beyond the Rust toolchain
# (scripts/setup.sh: rustfmt, clippy, Chromium for the dashboard's browser test, curl for the
# API examples), then runs every test of the workspace. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cargo test --locked "$@"
