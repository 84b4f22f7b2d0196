#!/usr/bin/env bash
# The contract against the OpenAPI document: schemathesis (installed by scripts/setup.sh in
# .venv-tools) with every check, against a fresh `reasonable serve` on a throw-away database.
# Two passes: a server without tokens, and one with a token for writes and reads (the token
# sent, and every request tried without it too). The hooks (scripts/schemathesis_hooks.py)
# give valid requests what a JSON Schema cannot say. Bounded: a fixed seed and a number of
# examples per operation, printed; every pass runs, and any failure fails.
#   SCHEMATHESIS_SEED (default 20261215), SCHEMATHESIS_EXAMPLES (default 100, what CI runs:
#   about 4 700 cases), SCHEMATHESIS_MIN_CASES (fail with fewer cases in all; default 0).
#   SCHEMATHESIS_FULL=1: the issue-26 run, 300 examples per operation and at least 10 000
#   cases in all (opt-in: several minutes more than CI's; BENCHMARKS.md has its figures).
set -euo pipefail
cd "$(dirname "$0")/.."

st=.venv-tools/bin/schemathesis
[ -x "$st" ] || { echo "schemathesis: not installed (run bash scripts/setup.sh)"; exit 1; }
seed=${SCHEMATHESIS_SEED:-20261215}
if [ "${SCHEMATHESIS_FULL:-0}" = 1 ]; then
  examples=${SCHEMATHESIS_EXAMPLES:-300}
  min_cases=${SCHEMATHESIS_MIN_CASES:-10000}
else
  examples=${SCHEMATHESIS_EXAMPLES:-100}
  min_cases=${SCHEMATHESIS_MIN_CASES:-0}
fi
bin=target/debug/reasonable
[ -x "$bin" ] || cargo build --locked -q

dir=$(mktemp -d)
server=""
trap '[ -n "$server" ] && { kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; }; rm -rf "$dir"' EXIT
token=schemathesis-token-0123456789abcdef
printf '%s\n' "$token" >"$dir/tokens.txt"
export SCHEMATHESIS_HOOKS=scripts.schemathesis_hooks
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"

# One pass against a fresh server: `$1` names it, the rest are the server's arguments and,
# after `--`, schemathesis's.
pass() {
  local name=$1; shift
  local serve_args=() st_args=()
  while [ $# -gt 0 ] && [ "$1" != "--" ]; do serve_args+=("$1"); shift; done
  [ $# -gt 0 ] && shift
  st_args=("$@")
  local port
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  "$bin" serve --addr "127.0.0.1:$port" --db "$dir/$name.db" --log warn "${serve_args[@]}" \
    2>"$dir/$name.log" &
  server=$!
  for _ in $(seq 100); do
    curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break
    sleep 0.1
  done
  echo "schemathesis ($name): seed $seed, $examples examples per operation, every check"
  local status=0
  "$st" --config-file api/schemathesis.toml run "http://127.0.0.1:$port/openapi.json" \
    --checks all --seed "$seed" --max-examples "$examples" --workers 2 --no-color \
    "${st_args[@]}" >"$dir/$name.out" 2>&1 || status=$?
  kill "$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
  server=""
  # The summary: failures, the phases, the number of cases generated, the seed.
  sed -n "/^=* SUMMARY/,\$p" "$dir/$name.out"
  if [ "$status" -ne 0 ]; then
    echo "schemathesis ($name): FAILED (exit $status); the report:"
    cat "$dir/$name.out"
    failed="$failed $name"
    return 0
  fi
  local n
  n=$(grep -Eo '[0-9]+ generated' "$dir/$name.out" | head -1 | grep -Eo '[0-9]+')
  cases=$((cases + ${n:-0}))
  echo "schemathesis ($name): 0 failures, ${n:-?} cases"
}

cases=0
failed=""
# Without tokens: every request is anyone's.
pass open
# With a token for writes and reads (`--auth-reads`): schemathesis sends it, and its
# `ignored_auth` check sends each request without it too (a 401 must come back).
pass token --token-file "$dir/tokens.txt" --auth-reads -- -H "Authorization: Bearer $token"
# Every pass runs; any failed pass fails the script.
if [ -n "$failed" ]; then
  echo "schemathesis: FAILED in pass(es):$failed (seed $seed)"
  exit 1
fi
if [ "$cases" -lt "$min_cases" ]; then
  echo "schemathesis: 0 failures but only $cases cases in all, fewer than $min_cases (seed $seed)"
  exit 1
fi
echo "schemathesis: 0 failures, $cases cases in all, seed $seed"
