#!/usr/bin/env bash
# Installs what reasonable needs beyond the Rust toolchain: rustfmt and clippy (lints),
# Chromium (the dashboard's browser test) and curl (the API docs' examples are run by a
# test), and schemathesis in .venv-tools (scripts/schemathesis.sh). Safe to run again; needs
# root or sudo for apt.
set -euo pipefail
cd "$(dirname "$0")/.."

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
# schemathesis (the API's contract test, scripts/schemathesis.sh), from PyPI into a virtual
# environment of its own; pinned, so that a run's seed gives the same cases.
if [ ! -x .venv-tools/bin/schemathesis ] || ! .venv-tools/bin/schemathesis --version 2>/dev/null | grep -q "4.32.5"; then
  python3 -m venv .venv-tools
  .venv-tools/bin/pip install -q --disable-pip-version-check "schemathesis==4.32.5"
fi
echo "setup: $(cargo --version), $(chromium --version 2>/dev/null || chromium-browser --version), $(.venv-tools/bin/schemathesis --version)"
