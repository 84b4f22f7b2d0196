#!/usr/bin/env bash
# The contract against the OpenAPI document: schemathesis (installed by scripts/setup.sh in
# .venv-tools) with every check, against a fresh `reasonable serve` on a throw-away database.
# Bounded: a fixed seed and a number of examples per operation, printed; any failure fails.
#   SCHEMATHESIS_SEED (default 20261215), SCHEMATHESIS_EXAMPLES (default 150).
set -euo pipefail
cd "$(dirname "$0")/.."

st=.venv-tools/bin/schemathesis
[ -x "$st" ] || { echo "schemathesis: not installed (run bash scripts/setup.sh)"; exit 1; }
seed=${SCHEMATHESIS_SEED:-20261215}
examples=${SCHEMATHESIS_EXAMPLES:-150}
bin=target/debug/reasonable
[ -x "$bin" ] || cargo build --locked -q

dir=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$bin" serve --addr "127.0.0.1:$port" --db "$dir/st.db" --log warn 2>"$dir/serve.log" &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$dir"' EXIT
for _ in $(seq 100); do
  curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break
  sleep 0.1
done

echo "schemathesis: seed $seed, $examples examples per operation, every check"
status=0
"$st" --config-file api/schemathesis.toml run "http://127.0.0.1:$port/openapi.json" \
  --checks all --seed "$seed" --max-examples "$examples" --workers 2 --no-color \
  >"$dir/st.out" 2>&1 || status=$?
# The summary: failures, the phases, the number of cases generated, the seed.
sed -n "/^=* SUMMARY/,\$p" "$dir/st.out"
if [ "$status" -ne 0 ]; then
  echo "schemathesis: FAILED (exit $status); the report:"
  cat "$dir/st.out"
  exit 1
fi
cases=$(grep -Eo '[0-9]+ generated' "$dir/st.out" | head -1)
echo "schemathesis: 0 failures, $cases cases, seed $seed"
