"""`twolink identify` end to end on a 1 M-sample CSV (target: ≤ 0.5 s,
≤ 64 MiB): wall time (best and median of REPEATS runs), user CPU and the peak RSS of the
process, for the CSV parse alone and three option sets. Prints Markdown table rows.

    .venv/bin/python benches/sysid/cli_e2e.py [REPEATS] [BINARY]

The file is `python benches/sysid/gen_data.py 1000000` (5 columns, 69 MB), kept in
target/ between runs. Time and memory come from the child's own rusage (`os.wait4`).
"""

import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import bench_md  # noqa: E402

DATA = bench_md.TARGET / "sysid-bench-1m.csv"
# (label, extra options, whether a failing exit is expected): a horizon larger than the
# data stops the run right after reading, which times the parse alone.
CASES = [
    ("CSV parse only (`--horizon 1000000`: the run stops after reading)",
     ["--horizon", "1000000"], True),
    ("`--split disjoint --no-compare` (order and horizon auto), report + PNG + JSON",
     ["--split", "disjoint", "--no-compare", "--report", "{work}/r.md", "--plot", "{work}/p.png"],
     False),
    ("`--order 4 --horizon 20 --split disjoint --no-compare`, JSON only",
     ["--order", "4", "--horizon", "20", "--split", "disjoint", "--no-compare"], False),
    ("defaults (paper split, order and horizon auto, comparison split), report + PNG + JSON",
     ["--report", "{work}/r.md", "--plot", "{work}/p.png"], False),
]


# Spawned by a small interpreter (`python -S`), which forks and execs the command and
# reports the child's rusage: Linux starts an exec'd program's peak-RSS figure at the
# resident size of the process that forked it, so a child of this benchmark process
# (NumPy and the peers' data loaded) would report ~100 MiB whatever it used.
LAUNCHER = """
import os, sys, time
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    fd = os.open(os.devnull, os.O_WRONLY)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    try:
        os.execv(sys.argv[1], sys.argv[1:])
    finally:
        os._exit(127)
_pid, status, usage = os.wait4(pid, 0)
print(time.perf_counter() - t0, usage.ru_utime, usage.ru_maxrss, os.waitstatus_to_exitcode(status))
"""


def run_once(cmd):
    """(wall seconds, user CPU seconds, peak RSS MiB, exit status) of one child process."""
    out = subprocess.run([sys.executable, "-S", "-c", LAUNCHER, *cmd], capture_output=True,
                         text=True, check=True).stdout.split()
    wall, cpu, rss_kib, code = float(out[0]), float(out[1]), int(out[2]), int(out[3])
    return wall, cpu, rss_kib / 1024.0, code


def measure(repeats=5, binary=None):
    """A list of (label, best wall, median wall, best user CPU, peak RSS MiB)."""
    binary = Path(binary or bench_md.TARGET / "release" / "twolink")
    if not binary.exists():
        bench_md.cargo_build("-p", "twolink")
    if not DATA.exists():
        sys.path.insert(0, str(Path(__file__).parent))
        import gen_data

        gen_data.write_csv(str(DATA), *gen_data.generate(1_000_000))
    rows = []
    with tempfile.TemporaryDirectory() as work:
        common = [str(binary), "identify", "--data", str(DATA), "--inputs", "tau1,tau2",
                  "--outputs", "q1,q2", "--out", f"{work}/m.json"]
        for label, options, fails in CASES:
            runs = [run_once(common + [o.format(work=work) for o in options]) for _ in range(repeats)]
            for *_figures, code in runs:
                if (code != 0) != fails:
                    raise SystemExit(f"`twolink identify` exited {code} in the case {label!r}")
            walls = [r[0] for r in runs]
            rows.append((label, min(walls), statistics.median(walls), min(r[1] for r in runs),
                         max(r[2] for r in runs)))
    return rows


def table_lines(rows, repeats):
    out = [f"| `twolink identify`, 1 M-sample CSV | best of {repeats} (s) | median (s) | "
           "user CPU (s) | peak RSS (MiB) |",
           "| --- | ---: | ---: | ---: | ---: |"]
    for label, best, median, cpu, rss in rows:
        out.append(f"| {label} | {best:.2f} | {median:.2f} | {cpu:.2f} | {rss:.0f} |")
    return out


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    binary = sys.argv[2] if len(sys.argv) > 2 else None
    print("machine:", bench_md.machine())
    print("\n".join(table_lines(measure(repeats, binary), repeats)))


if __name__ == "__main__":
    main()
