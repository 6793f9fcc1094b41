#!/usr/bin/env bash
# Wall time of the scheduled and physics LTV samples of two builds of the
# `scheduled_step` example, alternated on the report's four tasks: per task and
# controller the smallest of RUNS step medians and of RUNS p99 (µs) of each build. The
# smallest is the least disturbed by a shared or noisy machine; the instruction counts
# (valgrind's callgrind, BENCHMARKS.md) are the deterministic measure.
#
# Usage: benches/mpc/compare_scheduled_step.sh OLD_EXAMPLE NEW_EXAMPLE [RUNS]
# (each built with `cargo build --release -p twolink-pipeline --example scheduled_step`).
set -euo pipefail
old=$1 new=$2 runs=${3:-3}
printf '| task | controller | median old | median new | p99 old | p99 new |\n'
printf '| --- | --- | ---: | ---: | ---: | ---: |\n'
for task in swing circle figure line; do
    for kind in data physics; do
        old_runs=() new_runs=()
        for _ in $(seq "$runs"); do
            old_runs+=("$(TASK=$task KIND=$kind "$old" | sed -n 's/.*median \([0-9.]*\) ms, p99 \([0-9.]*\) ms.*/\1 \2/p')")
            new_runs+=("$(TASK=$task KIND=$kind "$new" | sed -n 's/.*median \([0-9.]*\) ms, p99 \([0-9.]*\) ms.*/\1 \2/p')")
        done
        python3 - "$task" "$kind" "${old_runs[@]}" -- "${new_runs[@]}" <<'EOF'
import sys

task, kind, *rest = sys.argv[1:]
split = rest.index("--")
old = [tuple(map(float, r.split())) for r in rest[:split]]
new = [tuple(map(float, r.split())) for r in rest[split + 1 :]]
best = lambda runs, i: min(r[i] for r in runs) * 1000.0
print(
    f"| {task} | {kind} | {best(old, 0):.0f} | {best(new, 0):.0f} "
    f"| {best(old, 1):.0f} | {best(new, 1):.0f} |"
)
EOF
    done
done
