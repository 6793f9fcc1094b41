"""Cost of simulating the plant: the FMU under fmpy against what a user would otherwise
write, scipy's solve_ivp on the same dynamics, on the same 10 s multisine run with a
0.01 s zero-order-hold grid. Prints a table with ratios and the accuracy of each
against DOP853 at rtol = atol = 1e-12.

    .venv/bin/python benches/plant/bench_plant.py [--write]

(`--write` replaces the "Plant" section of BENCHMARKS.md; `benches/run_all.py` runs this
with every other benchmark and writes them all.) Needs target/fmu/twolink_plant.fmu
(`cargo run --release -- package`). Second table: the plant's RK4 in Rust
(`src/arm/examples/rk4_timing.rs`) against a plain C RK4 of the same ODE
(`benches/plant/rk4.c`, built here with `gcc -O2`), same run, best of 20 each.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benches"))
import bench_md  # noqa: E402
import reference_arm as ref  # noqa: E402
from fmi_harness import Slave  # noqa: E402

FMU = str(bench_md.TARGET / "fmu" / "twolink_plant.fmu")
P = ref.ArmParams()
T = np.linspace(0.0, 10.0, 1001)
TAU = np.array([ref.multisine_torque(P, t) for t in T])
EQUAL_ACCURACY = "scipy solve_ivp DOP853, rtol 1e-9 atol 1e-11 (the default FMU's accuracy)"


def fmu_run(integrator=None):
    """The FMU under fmpy; `integrator` = 0 selects its RK4 (default: DOP853)."""
    s = Slave(FMU)
    if integrator is not None:
        s.raw.setInteger([s.vr["integrator"]], [integrator])
    # The reference run starts hanging with P's damping; the FMU's defaults differ.
    h = ref.HANGING
    s.initialize(b1=P.b1, b2=P.b2, q1_0=h[0], q2_0=h[1], dq1_0=h[2], dq2_0=h[3])
    vr_tau = [s.vr["tau1"], s.vr["tau2"]]
    vr_q = [s.vr[n] for n in ("q1", "q2", "dq1", "dq2")]
    out = [s.raw.getReal(vr_q)]
    for k in range(len(T) - 1):
        s.raw.setReal(vr_tau, list(TAU[k]))
        s.raw.doStep(T[k], T[k + 1] - T[k])
        out.append(s.raw.getReal(vr_q))
    s.free()
    return np.array(out)


def scipy_run(method, rtol, atol):
    x = ref.HANGING.copy()
    out = [x]
    for k in range(len(T) - 1):
        u = TAU[k]
        sol = solve_ivp(lambda _t, s: np.concatenate([s[2:], ref.acceleration(P, s[:2], s[2:], u)]),
                        (T[k], T[k + 1]), x, method=method, rtol=rtol, atol=atol)
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def timed(fn, repeats):
    best, result = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def rk4_rows():
    """Rust integrator vs the plain C loop: (name, best seconds, final state)."""
    bench_md.cargo_build("-p", "twolink-arm", "--example", "rk4_timing")
    rust = bench_md.TARGET / "release" / "examples" / "rk4_timing"
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        c_exe = Path(tmp) / "rk4"
        subprocess.run(["gcc", "-O2", "-o", str(c_exe), str(REPO / "benches" / "plant" / "rk4.c"),
                        "-lm"], check=True)
        # Alternate the two, three rounds each, best overall: the machine is shared.
        best = {"Rust": float("inf"), "C": float("inf")}
        state = {}
        for _ in range(3):
            for name, exe in (("Rust", rust), ("C", c_exe)):
                r = json.loads(subprocess.run([str(exe), "20"], capture_output=True, text=True,
                                              check=True).stdout)
                best[name] = min(best[name], r["best_seconds"])
                state[name] = np.array(r["final_state"])
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    out.append(("Rust `Integrator::advance` with `Method::Rk4` (twolink-arm, the plant FMU at integrator = 0)",
                best["Rust"], state["Rust"]))
    out.append((f"plain C RK4, same ODE (`benches/plant/rk4.c`, {gcc}, -O2)", best["C"], state["C"]))
    return out


def measure():
    """Every measurement of the Plant section, in one run: a dict `section` renders."""
    reference = ref.simulate_zoh(P, ref.HANGING, T, TAU)
    rows = [
        ("plant FMU under fmpy (default DOP853, 1 substep of 0.01 s per step)", lambda: fmu_run(), 5),
        ("plant FMU under fmpy (integrator = 0: RK4, 40 substeps per step)", lambda: fmu_run(0), 5),
        # At every tolerance from 1e-9 down DOP853 takes about one step per 0.01 s hold
        # interval and lands within ~1e-13 rad: the FMU's default accuracy.
        (EQUAL_ACCURACY, lambda: scipy_run("DOP853", 1e-9, 1e-11), 1),
        ("scipy solve_ivp RK45, rtol 1e-8 atol 1e-10", lambda: scipy_run("RK45", 1e-8, 1e-10), 1),
        ("scipy solve_ivp DOP853, rtol 1e-12 atol 1e-12 (the reference)", lambda: scipy_run("DOP853", 1e-12, 1e-12), 1),
    ]
    results = []
    for name, fn, repeats in rows:
        seconds, x = timed(fn, repeats)
        err = np.max(np.abs(x[:, :2] - reference[:, :2]))
        results.append((name, seconds, err))
    return {"fmu_vs_scipy": results, "rk4": rk4_rows(), "machine": bench_md.machine()}


def section(res):
    """The "## Plant" section of BENCHMARKS.md from `measure`'s results."""
    results = res["fmu_vs_scipy"]
    base = results[0][1]
    lines = [
        "## Plant",
        "",
        "The plant FMU against solving the same dynamics with scipy, on the same 10 s run",
        "(multisine torque, 0.01 s zero-order-hold grid, 1000 communication steps; the FMU",
        "times include fmpy's per-call overhead of setReal/doStep/getReal). Best of 5 for the",
        "FMU, one run for scipy. Machine: " + res["machine"] + ".",
        "",
        "| what | wall time, 10 s run (s) | ratio vs FMU | max abs(q - q_DOP853) (rad) |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, seconds, err in results:
        lines.append(f"| {name} | {seconds:.3f} | {seconds / base:.1f}× | {err:.1e} |")
    rk4 = res["rk4"]
    lines += [
        "",
        "The integrator alone, Rust against a plain C loop of the same ODE and RK4 (10 s run,",
        "1,000 steps of 0.01 s × 40 substeps = 160,000 evaluations of q̈; τ = (150 sin 0.7t + 400,",
        "−60 cos 1.3t), b = (10, 5)); best of 20 runs, three alternating rounds:",
        "",
        "| what | wall time, 10 s run (ms) | ratio vs C | max abs(x − x_C) at 10 s |",
        "| --- | ---: | ---: | ---: |",
    ]
    c_seconds, c_state = rk4[1][1], rk4[1][2]
    for name, seconds, state in rk4:
        lines.append(f"| {name} | {seconds * 1e3:.2f} | {seconds / c_seconds:.2f}× | "
                     f"{np.max(np.abs(state - c_state)):.1e} |")
    return "\n".join(lines) + "\n"


def main():
    text = section(measure())
    print(text)
    if "--write" in sys.argv:
        bench_md.replace_section(text)


if __name__ == "__main__":
    main()
