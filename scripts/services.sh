#!/usr/bin/env bash
# The engines the multi-machine tests run on, on this machine only (loopback, no network):
# PostgreSQL (the service's shared store, tests/it/replicas.rs and the store's tests) and a
# one-node Slurm cluster (munge, slurmctld, slurmd; tests/it/slurm.rs). Debian's packages;
# needs root (or sudo) for apt and the daemons.
#
#   bash scripts/services.sh install   # apt: postgresql, slurm-wlm, munge (when missing)
#   bash scripts/services.sh start     # starts both; prints the variables the tests read
#   bash scripts/services.sh stop      # stops what `start` started
#
# `start` prints `export REASONABLE_TEST_POSTGRES=postgres://...` (a superuser on
# 127.0.0.1:54329 that may create databases; each test makes its own) and
# `export REASONABLE_TEST_SLURM=1`; scripts/test.sh evaluates them. State lives under
# $REASONABLE_SERVICES_DIR (default /tmp/reasonable-services); Slurm's configuration is
# written to /etc/slurm/slurm.conf, its default place, from `slurmd -C` (this machine's
# cores and memory), and an existing file not written here is never replaced.
set -euo pipefail

dir=${REASONABLE_SERVICES_DIR:-/tmp/reasonable-services}
pg_port=${REASONABLE_PG_PORT:-54329}
pg_bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)
slurm_conf=/etc/slurm/slurm.conf
marker="# written by reasonable's scripts/services.sh"
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi

log() { echo "services: $*" >&2; }

install_packages() {
  local missing=()
  [ -n "$pg_bin" ] && [ -x "$pg_bin/postgres" ] || missing+=(postgresql)
  command -v slurmctld >/dev/null 2>&1 || missing+=(slurm-wlm)
  command -v munged >/dev/null 2>&1 || missing+=(munge)
  if [ ${#missing[@]} -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update -qq
    $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

start_postgres() {
  pg_bin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
  local data="$dir/pg"
  $sudo mkdir -p "$dir"
  $sudo chmod 755 "$dir"
  if [ ! -f "$data/PG_VERSION" ]; then
    $sudo install -d -o postgres -g postgres -m 700 "$data"
    # Trust on loopback: a throw-away cluster for tests, reachable from this machine only.
    $sudo runuser -u postgres -- "$pg_bin/initdb" -D "$data" -U reasonable -A trust \
      -E UTF8 --no-locale >/dev/null
  fi
  if ! $sudo runuser -u postgres -- "$pg_bin/pg_ctl" -D "$data" status >/dev/null 2>&1; then
    $sudo runuser -u postgres -- "$pg_bin/pg_ctl" -D "$data" -w -t 60 -l "$data/log" \
      -o "-c listen_addresses=127.0.0.1 -p $pg_port -k $data -c max_connections=300" start >/dev/null
  fi
  "$pg_bin/psql" -qAt -h 127.0.0.1 -p "$pg_port" -U reasonable -d postgres \
    -c "SELECT 1 FROM pg_database WHERE datname = 'reasonable'" | grep -q 1 ||
    "$pg_bin/createdb" -h 127.0.0.1 -p "$pg_port" -U reasonable reasonable
  log "PostgreSQL $("$pg_bin/postgres" --version | awk '{print $3}') on 127.0.0.1:$pg_port ($data)"
}

stop_postgres() {
  local data="$dir/pg"
  [ -n "$pg_bin" ] && [ -f "$data/PG_VERSION" ] || return 0
  $sudo runuser -u postgres -- "$pg_bin/pg_ctl" -D "$data" -m fast -w stop >/dev/null 2>&1 || true
}

start_slurm() {
  if [ -f "$slurm_conf" ] && ! grep -qF "$marker" "$slurm_conf"; then
    log "$slurm_conf exists and was not written here: using it as it is"
  else
    local node
    # This machine as `slurmd -C` sees it: its name, cores and memory.
    node=$(slurmd -C | head -n 1)
    $sudo mkdir -p /etc/slurm "$dir/slurm/ctld" "$dir/slurm/d"
    $sudo tee "$slurm_conf" >/dev/null <<EOF
$marker: one node, this machine.
ClusterName=reasonable
SlurmctldHost=$(hostname -s)
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$dir/slurm/ctld
SlurmdSpoolDir=$dir/slurm/d
SlurmctldPidFile=$dir/slurm/slurmctld.pid
SlurmdPidFile=$dir/slurm/slurmd.pid
SlurmctldLogFile=$dir/slurm/slurmctld.log
SlurmdLogFile=$dir/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
MpiDefault=none
ReturnToService=2
SchedulerParameters=sched_interval=1
SchedulerTimeSlice=5
MinJobAge=600
$node State=UNKNOWN
PartitionName=main Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  fi
  if ! pgrep -x munged >/dev/null; then
    $sudo install -d -o munge -g munge -m 755 /run/munge
    $sudo runuser -u munge -- /usr/sbin/munged
  fi
  pgrep -x slurmctld >/dev/null || $sudo slurmctld
  pgrep -x slurmd >/dev/null || $sudo slurmd
  # Up when the node takes jobs (idle), within 30 s.
  for _ in $(seq 1 60); do
    if sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
      log "Slurm $(sinfo -V | awk '{print $2}'): $(sinfo -h -o '%n %c cores %m MB %t')"
      return 0
    fi
    sleep 0.5
  done
  log "Slurm did not come up: $(sinfo 2>&1 | tail -n 2)"
  return 1
}

stop_slurm() {
  # Only the daemons this script's configuration runs (their pid files are ours).
  for d in slurmd slurmctld; do
    local pidfile="$dir/slurm/$d.pid"
    if [ -f "$pidfile" ]; then
      $sudo kill "$(cat "$pidfile")" 2>/dev/null || true
    fi
  done
  if [ -f /run/munge/munged.pid ] && grep -qF "$marker" "$slurm_conf" 2>/dev/null; then
    $sudo kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
  fi
}

case "${1:-}" in
  install) install_packages ;;
  start)
    install_packages
    start_postgres
    start_slurm
    echo "export REASONABLE_TEST_POSTGRES=postgres://reasonable@127.0.0.1:$pg_port/reasonable"
    echo "export REASONABLE_TEST_SLURM=1"
    ;;
  stop)
    stop_slurm
    stop_postgres
    ;;
  *)
    echo "usage: bash scripts/services.sh install|start|stop" >&2
    exit 2
    ;;
esac
