#!/usr/bin/env bash
# Installs what reasonable needs beyond the Rust toolchain: rustfmt and clippy (lints),
# Chromium (the dashboard's browser test) and curl (the API docs' examples are run by a
# test), PostgreSQL, Slurm and munge (scripts/services.sh: the replicas' and the cluster's
# tests), and in .venv-tools schemathesis (scripts/schemathesis.sh), kubernetes-validate and
# check-jsonschema (the deploy files against the Kubernetes API's and the Compose
# specification's schemas, which those packages ship). Safe to run again; needs root or sudo
# for apt.
set -euo pipefail
cd "$(dirname "$0")/.."

if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || true
fi

missing=()
command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || missing+=(chromium)
command -v curl >/dev/null 2>&1 || missing+=(curl)
ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1 || missing+=(postgresql)
command -v slurmctld >/dev/null 2>&1 || missing+=(slurm-wlm)
command -v munged >/dev/null 2>&1 || missing+=(munge)
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# schemathesis (the API's contract test, scripts/schemathesis.sh) and the deploy files'
# validators, from PyPI into a virtual environment of their own; pinned, so that a run's seed
# gives the same cases and a schema the same verdict.
tools=("schemathesis==4.32.5" "kubernetes-validate==1.37.0" "check-jsonschema==0.40.0")
if [ ! -x .venv-tools/bin/schemathesis ] || ! .venv-tools/bin/schemathesis --version 2>/dev/null | grep -q "4.32.5" \
  || ! .venv-tools/bin/kubernetes-validate --version 2>/dev/null | grep -q "1.37.0" \
  || ! .venv-tools/bin/check-jsonschema --version 2>/dev/null | grep -q "0.40.0"; then
  python3 -m venv .venv-tools
  .venv-tools/bin/pip install -q --disable-pip-version-check "${tools[@]}"
fi
echo "setup: $(cargo --version), $(chromium --version 2>/dev/null || chromium-browser --version), $(.venv-tools/bin/schemathesis --version)"
