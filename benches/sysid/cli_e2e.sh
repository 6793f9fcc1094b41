#!/usr/bin/env bash
# End-to-end `twolink identify` on a 1 M-sample CSV (issue 11's target: ≤ 0.5 s, ≤ 64 MiB):
# best wall time of REPEATS runs and the peak RSS, printed as BENCHMARKS.md table rows.
# Also the CSV parse alone (a horizon too large for the data: the run stops right after
# reading). Usage: bash benches/sysid/cli_e2e.sh [REPEATS] [BINARY]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
repeats="${1:-5}"
bin="${2:-$repo/target/release/twolink}"
[ -x "$bin" ] || (cd "$repo" && cargo build --release --quiet)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
data="$repo/target/sysid-bench-1m.csv"
[ -f "$data" ] || "$repo/.venv/bin/python" "$repo/benches/sysid/gen_data.py" 1000000 "$data"
common=(identify --data "$data" --inputs tau1,tau2 --outputs q1,q2 --out "$work/m.json")
measure() { # label, extra args…
  local label="$1"; shift
  local best="" cpu="" rss=0
  for _ in $(seq "$repeats"); do
    /usr/bin/time -f "%e %U %M" -o "$work/t" "$bin" "${common[@]}" "$@" >/dev/null 2>&1 || true
    # A failing run (the parse-only row) gets "Command exited with non-zero status N"
    # before the figures: the figures are the last line.
    read -r wall user kb < <(tail -n 1 "$work/t")
    cpu=$(python3 -c "print(min(float('$user'), float('${cpu:-inf}')))")
    best=$(python3 -c "print(min(float('$wall'), float('${best:-inf}')))")
    rss=$(( kb > rss ? kb : rss ))
  done
  printf '| %s | %.2f s (user CPU %.2f s) | %d MiB |\n' "$label" "$best" "$cpu" $(( (rss + 1023) / 1024 ))
}
echo "machine: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg), best of $repeats"
measure "\`twolink identify\` CSV parse only, 1 M rows (5 columns, 69 MB)" --horizon 1000000
measure "\`twolink identify\` CLI end to end, 1 M-sample CSV (parse + identify + report + PNG + JSON), \`--split disjoint --no-compare\`" \
  --order 4 --horizon 20 --split disjoint --no-compare --report "$work/r.md" --plot "$work/p.png"
measure "same, without report and PNG" --order 4 --horizon 20 --split disjoint --no-compare
measure "\`twolink identify\` at the defaults (\`--split paper\`, order and horizon auto, comparison split), report + PNG + JSON" \
  --report "$work/r.md" --plot "$work/p.png"
