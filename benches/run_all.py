"""Every benchmark of the project in one run, and one table of the results.

    .venv/bin/python benches/run_all.py [--write] [--quick]

Runs, one after the other on the same machine: the MPC sample with both Rust solvers and
the Python peers, the scaling in the prediction horizon and the 100 s closed loop under
the Rust master and a plain fmpy loop (`benches/mpc/bench_mpc.py`); identification
against SIPPY and nfoursid (`benches/sysid/compare.py`) and `twolink identify` end to end
on 1 M samples (`benches/sysid/cli_e2e.py`); the plant FMU against scipy and its RK4
against a plain C loop (`benches/plant/bench_plant.py`). Prints the "At a glance" table
(each row with its target, where the project set one) and the detailed sections;
`--write` replaces those sections of BENCHMARKS.md. `--quick` runs fewer samples and
skips the 100 k and 1 M peer runs (a smoke run: do not write its figures).

Needs `bash tests/setup.sh`, `.venv/bin/pip install -r benches/requirements.txt`,
`cargo run --release -- package` (target/fmu) and `cargo build --release`; 3 to 4 min
on a 2-core machine (three runs on 2026-12-22: 2.6, 2.9 and 3.5 min).
"""

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
for sub in ("", "mpc", "plant", "sysid"):
    sys.path.insert(0, str(HERE / sub))
import bench_md  # noqa: E402
import bench_mpc  # noqa: E402
import bench_plant  # noqa: E402
import cli_e2e  # noqa: E402
import compare  # noqa: E402



def find(rows, prefix):
    """The first row whose label starts with `prefix` (None when that tool did not run)."""
    return next((r for r in rows if r[0].startswith(prefix)), None)


def met(ok):
    return "yes" if ok else "**no**"


def glance(mpc, plant, sysid, cli, cli_repeats, quick):
    rows = []

    def add(what, measured, compared="", target="", verdict=""):
        rows.append(f"| {what} | {measured} | {compared} | {target} | {verdict} |")

    ours = find(mpc["table"], "Rust `Mpc::step`, active set")
    add("MPC sample, paper QP with soft bounds (estimator + QP data + solve), Rust active set",
        f"{ours[1]:.1f} µs median, {ours[2]:.1f} µs p99", "", "≤ 10 µs median, ≤ 50 µs p99",
        met(ours[1] <= 10 and ours[2] <= 50))
    for prefix, what in (("Rust `Mpc::step`, Clarabel", "same, Rust with Clarabel"),
                         ("Python clarabel", "Python Clarabel"), ("Python OSQP", "Python OSQP"),
                         ("Python quadprog", "Python quadprog"), ("Python DAQP", "Python DAQP"),
                         ("Python qpOASES", "Python qpOASES")):
        r = find(mpc["table"], prefix)
        if r is None or r[1] is None:
            add(f"same QPs, {what}", r[0].split(": ", 1)[1] if r else "not run")
            continue
        add(f"same QPs, {what}", f"{r[1]:.1f} µs median, {r[2]:.1f} µs p99",
            f"{r[1] / ours[1]:.1f}× the Rust active set (median); max |Δu difference| {r[4]} N·m")
    base = mpc["scaling"][0]
    for horizon, (nv, nc), init, rss, med, p99, _used in mpc["scaling"][1:]:
        ratio = med / base[4]
        add(f"MPC sample at Np = {horizon:,} ({nv} × {nc} QP)",
            f"{med:.1f} µs median; `Mpc::new` {init * 1e3:.1f} ms; peak RSS {rss / 1024:.1f} MiB",
            f"{ratio:.2f}× Np = 100", "≤ 10× Np = 100" if horizon == 1000 else "",
            met(ratio <= 10) if horizon == 1000 else "")
    for name, rust, fmpy in mpc["loops"]:
        if fmpy is None:
            add(f"100 s closed loop, {name}, Rust master", f"{rust * 1e3:.1f} ms")
            continue
        add(f"100 s closed loop (2,000 steps), {name}, Rust master", f"{rust * 1e3:.1f} ms",
            f"plain fmpy loop {fmpy * 1e3:.1f} ms: {fmpy / rust:.1f}×, "
            f"{(fmpy - rust) / 2000 * 1e6:.1f} µs fmpy overhead per step", "≤ 50 ms",
            met(rust <= 0.05))

    # Each FMU integrator against the scipy run that is at least as accurate (the
    # DOP853 run at the default FMU's accuracy; RK45 is cheaper but less accurate).
    scipy_equal = find(plant["fmu_vs_scipy"], bench_plant.EQUAL_ACCURACY)
    for fmu in plant["fmu_vs_scipy"][:2]:
        add(fmu[0].replace("plant FMU under fmpy", "plant FMU under fmpy, 10 s run"),
            f"{fmu[1] * 1e3:.0f} ms, error {fmu[2]:.1e} rad",
            f"scipy DOP853 rtol 1e-9 ({scipy_equal[2]:.1e} rad, as accurate or more): "
            f"{scipy_equal[1] / fmu[1]:.0f}× slower")
    rust_rk4, c_rk4 = plant["rk4"][0], plant["rk4"][1]
    add("plant RK4, 160,000 evaluations of q̈ (Rust `Integrator::advance`)",
        f"{rust_rk4[1] * 1e3:.2f} ms", f"plain C RK4 {c_rk4[1] * 1e3:.2f} ms: "
        f"{rust_rk4[1] / c_rk4[1]:.2f}×", "≤ 1.1× C", met(rust_rk4[1] <= 1.1 * c_rk4[1]))

    for label, res in sysid:
        if not label.startswith("synthetic"):
            continue
        ref = res["twolink-sysid"]
        peers = []
        for tool in ("SIPPY", "nfoursid"):
            r = res.get(tool, {})
            peers.append(f"{tool} " + (f"{r['time_s']:.2f} s, {r['peak_mib']:.0f} MiB: "
                                       f"{r['time_s'] / ref['time_s']:.0f}×" if "time_s" in r
                                       else r.get("error", "not run").split(":")[0]))
        add(f"identification, {label} samples (order 4, MOESP, data in memory)",
            f"{ref['time_s'] * 1e3:.1f} ms, {ref['peak_mib']:.0f} MiB", "; ".join(peers))
    for label, best, median, cpu, rss in cli:
        target = label.startswith("`--split disjoint --no-compare`")
        add(f"`twolink identify` end to end, 1 M samples: {label}",
            f"{best:.2f} s best of {cli_repeats}, {median:.2f} s median; {rss:.0f} MiB", "",
            "≤ 0.5 s, ≤ 64 MiB" if target else "", met(median <= 0.5 and rss <= 64) if target else "")

    header = [
        "## At a glance",
        "",
        "Every row below was measured in one run of `.venv/bin/python benches/run_all.py"
        + (" --quick" if quick else "") + " --write`,",
        "which also wrote the MPC, Identification and Plant sections after it. Machine: "
        + bench_md.machine() + " at the end of the run. The identify target (≤ 0.5 s,",
        "set when that run took 1.10 s) is judged on the median. Ratios compare rows of this run only: this machine is a shared virtual one whose",
        "speed moves between periods of the same day (two runs of this script on 2026-12-22 gave",
        "the unchanged Rust Clarabel sample 3.5 and 4.0 ms, the unchanged plant RK4 9.2 and",
        "11.0 ms), so figures from different runs compare only roughly.",
        "",
        "| benchmark | measured | compared with | target | met? |",
        "| --- | --- | --- | --- | --- |",
    ]
    return "\n".join(header + rows) + "\n"


def sysid_section(sysid, cli, cli_repeats):
    lines = [
        "## Identification",
        "",
        "`twolink-sysid` (MOESP, horizon 20, order 4) against SIPPY (`sippy-unipi`, its",
        "MOESP) and `nfoursid` (PO-MOESP), same data, same run, same protocol: record means",
        "removed, estimation on the first half, simulation fit on the second half with x0",
        "estimated by least squares (one NumPy routine scores every tool's A, B, C, D). \"identify",
        "time\" is the identification call only, data already in memory (best of 3 for",
        "twolink-sysid, one run for the Python tools); the CSV parse of twolink is shown in",
        "brackets. Peak RSS is the whole process's high-water mark (data included; the Python",
        "figure in brackets is the interpreter + NumPy + data before the call). Synthetic data:",
        "`benches/sysid/gen_data.py` (arm-like 2×2 system, modes 0.36 Hz and 1.0 Hz, PRBS",
        "±300/±100 plus input noise, output noise 1e-3). Machine: " + bench_md.machine() + ".",
        "Produced by `benches/sysid/compare.py` (driver: `cargo build --release -p",
        "twolink-sysid --example sysid_bench`) inside `benches/run_all.py`.",
        "",
        *compare.table_lines(sysid),
        "",
        "The command-line tool end to end on the 1 M-sample file (`benches/sysid/cli_e2e.py`:",
        "the whole process, CSV parse, identification, validation and the files written):",
        "",
        *cli_e2e.table_lines(cli, cli_repeats),
    ]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--write", action="store_true", help="replace the sections of BENCHMARKS.md")
    ap.add_argument("--quick", action="store_true", help="a smoke run: fewer samples and sizes")
    args = ap.parse_args()
    bench_md.cargo_build("-p", "twolink-sysid", "--example", "sysid_bench")
    bench_md.cargo_build("-p", "twolink")

    def say(what):
        print(f"-- {what}", file=sys.stderr, flush=True)

    say("MPC: both Rust solvers, the Python peers, the horizon scaling, the closed loops")
    mpc = bench_mpc.measure(200 if args.quick else 2000)
    say("identification against SIPPY and nfoursid")
    sysid = compare.measure((20000,) if args.quick else (20000, 100000, 1000000),
                            repeat=1 if args.quick else 3)
    say("twolink identify on 1 M samples")
    cli_repeats = 1 if args.quick else 5
    cli = cli_e2e.measure(cli_repeats)
    say("plant against scipy and C")
    plant = bench_plant.measure()

    sections = [glance(mpc, plant, sysid, cli, cli_repeats, args.quick), bench_mpc.section(mpc),
                sysid_section(sysid, cli, cli_repeats), bench_plant.section(plant)]
    print("\n".join(sections))
    if args.write:
        for text in sections:
            bench_md.replace_section(text)


if __name__ == "__main__":
    main()
