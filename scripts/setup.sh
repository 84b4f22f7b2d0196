#!/usr/bin/env bash
# Installs what reasonable needs beyond the Rust toolchain: rustfmt and clippy (lints),
# Chromium (the dashboard's browser test) and curl (the API docs' examples are run by a
# test). Safe to run again; needs root or sudo for apt.
set -euo pipefail

if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || true
fi

missing=()
command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || missing+=(chromium)
command -v curl >/dev/null 2>&1 || missing+=(curl)
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
echo "setup: $(cargo --version), $(chromium --version 2>/dev/null || chromium-browser --version)"
