#!/usr/bin/env bash
# The loop benchmark (benches/loop_pty.rs) in two placements: as the scheduler places the
# loop and the simulator, and both on one CPU with the kernel's unbound workqueue (whose
# worker moves a pty's bytes) confined to that CPU, so that no pty trip needs a cross-CPU
# wake-up. The second needs root to write the workqueue mask; the mask is put back on exit.
#
#   scripts/bench-loop-pty.sh            # CPU 0, LOOP_PTY_SECONDS per baud (default 4)
#   LOOP_PTY_CPU=1 scripts/bench-loop-pty.sh
set -euo pipefail
cd "$(dirname "$0")/.."

cpu=${LOOP_PTY_CPU:-0}
unset LOOP_PTY_CPU
export LOOP_PTY_SECONDS=${LOOP_PTY_SECONDS:-4}
mask_file=/sys/devices/virtual/workqueue/cpumask

# The simulator's start-up lines left out.
bench() { cargo bench -q --bench loop_pty 2> >(grep -v '^tendon sim:' >&2); }

cargo bench -q --bench loop_pty --no-run
bench

if [ ! -w "$mask_file" ]; then
    echo "one-CPU placement skipped: confining the kernel's workqueue needs root ($mask_file)"
    exit 0
fi
old_mask=$(cat "$mask_file")
trap 'echo "$old_mask" > "$mask_file"' EXIT
printf '%x\n' $((1 << cpu)) > "$mask_file"
LOOP_PTY_CPU=$cpu bench
