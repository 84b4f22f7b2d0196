#!/usr/bin/env bash
# Installs what reasonable needs beyond the Rust toolchain: rustfmt and clippy (lints), and
# Chromium (the dashboard's browser test). Safe to run again; needs root or sudo for apt.
set -euo pipefail

if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || true
fi

if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
echo "setup: $(cargo --version), $(chromium --version 2>/dev/null || chromium-browser --version)"
