#!/usr/bin/env bash
# Multi-host training on one machine: two processes, one CPU device each, joined by
# jax.distributed over loopback. On real hosts, run the same command on each machine with
# --coordinator set to process 0's address and --process-id 0, 1, ...
#
#   bash scripts/two_processes.sh OUT [train flags...]
#
# Process 0 writes the run directory OUT (loadable like any run); both print to OUT.log.<k>.
set -euo pipefail
out=${1:?usage: two_processes.sh OUT [train flags...]}
shift
port=${PORT:-$(python3 -c 'import socket; s = socket.socket(); s.bind(("", 0)); print(s.getsockname()[1])')}
sags=${SAGS_BRAX:-sags-brax}
mkdir -p "$(dirname "$out")"
pids=()
for k in 0 1; do
  $sags train --coordinator "127.0.0.1:$port" --num-processes 2 --process-id "$k" \
    --out "$out" --quiet "$@" > "$out.log.$k" 2>&1 &
  pids+=($!)
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=$?; done
if [ "$status" -ne 0 ]; then tail -n 5 "$out.log.0" "$out.log.1" >&2; fi
exit "$status"
