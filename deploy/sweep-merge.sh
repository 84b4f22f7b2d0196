#!/usr/bin/env bash
# Joins the shards under OUT_ROOT (from deploy/sweep-shard.sh) into OUT_ROOT/merged. `reasonable
# sweep merge` refuses shards of different sweeps and a set with a run missing, so run this once
# every shard has finished (Slurm: --dependency=afterok; Kubernetes: kubectl wait).
#
# usage: deploy/sweep-merge.sh OUT_ROOT      (REASONABLE_BIN: the binary to use)
set -euo pipefail
out_root=${1:?usage: deploy/sweep-merge.sh OUT_ROOT}
bin=${REASONABLE_BIN:-reasonable}
shopt -s nullglob
shards=("$out_root"/shard-*-of-*)
if [ ${#shards[@]} -eq 0 ]; then
  echo "sweep-merge.sh: no shard-K-of-N directory under $out_root" >&2
  exit 2
fi
exec "$bin" sweep merge "${shards[@]}" --out "$out_root/merged"
