#!/usr/bin/env bash
# Two (or more) `twolink` builds on the 1 M-sample CSV, runs alternated so that both see
# the same machine state: on a VM with steal time the best-of-N of one build run after
# the other differs by more than the change being measured. Prints min and median wall
# time, median user CPU and peak RSS per build.
# Usage: bash benches/sysid/compare_builds.sh RUNS BIN_A BIN_B [...] -- [identify options]
#   e.g. bash benches/sysid/compare_builds.sh 8 old/twolink target/release/twolink -- \
#          --order 4 --horizon 20 --split disjoint --no-compare
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
runs="$1"; shift
bins=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do bins+=("$1"); shift; done
[ $# -gt 0 ] && shift # the "--"
data="$repo/target/sysid-bench-1m.csv"
[ -f "$data" ] || "$repo/.venv/bin/python" "$repo/benches/sysid/gen_data.py" 1000000 "$data"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
for _ in $(seq "$runs"); do
  for k in "${!bins[@]}"; do
    /usr/bin/time -f "$k %e %U %M" -a -o "$work/times" "${bins[$k]}" identify --data "$data" \
      --inputs tau1,tau2 --outputs q1,q2 --out "$work/m.json" "$@" >/dev/null 2>&1 || true
  done
done
echo "machine: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg); $runs runs each, alternated; options: $*"
python3 - "$work/times" "${bins[@]}" <<'EOF'
import statistics, sys
runs = {}
for line in open(sys.argv[1]):
    p = line.split()
    if len(p) == 4 and p[0].isdigit():  # skip "Command exited with non-zero status"
        runs.setdefault(int(p[0]), []).append((float(p[1]), float(p[2]), int(p[3])))
print("| build | wall min (s) | wall median (s) | user CPU median (s) | peak RSS (MiB) |")
print("| --- | ---: | ---: | ---: | ---: |")
for k, v in sorted(runs.items()):
    wall, user = [x[0] for x in v], [x[1] for x in v]
    print(f"| {sys.argv[2 + k]} | {min(wall):.2f} | {statistics.median(wall):.2f} | "
          f"{statistics.median(user):.2f} | {(max(x[2] for x in v) + 1023) // 1024} |")
EOF
