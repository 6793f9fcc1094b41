"""Robustness sweep throughput: runs per second per core of

* `twolink sweep SPEC --out T.csv` on this machine (all cores),
* `python -m twolink.sweep` (twolink.sweep.run) on a dask LocalCluster of one
  single-threaded worker per core,
* fmpy's own dask pattern (its `parameter_variation.py` example: the samples cut into
  dask partitions, one `FMU2Slave` per FMU and partition, `reset()` per sample) on the
  same cluster, the same FMU files, the same settings and the same parameter draws,
  with the master loop written in Python (what its users write),

on the example spec (`examples/sweep_payload.toml`: 15 s set-point loops, 300 steps)
with its sample count replaced by --samples. The fmpy runs' RMS errors are checked
against the table's (the same loops: they must agree to rounding).

    .venv/bin/python benches/sweep/bench_sweep.py --samples 10000

(after `bash tests/setup.sh` and `cargo build --release`). Prints a Markdown table.
"""

import argparse
import csv
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benches"))
from bench_md import TARGET, machine, replace_section  # noqa: E402

TWOLINK = TARGET / "release" / "twolink"
SPEC = REPO / "examples" / "sweep_payload.toml"
sys.path.insert(0, str(REPO / "python"))
os.environ["TWOLINK"] = str(TWOLINK)
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO / "python"), os.environ.get("PYTHONPATH")]))


def fmpy_partition(rows, plant_fmu, mpc_fmu, settings, connections, step, n_steps, errors_from):
    """One dask partition in fmpy's pattern: each FMU instantiated once, reset per sample.
    Returns (sample id, RMS error per tracked output) per row."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, variables = {}, {}
    for name, path in (("plant", plant_fmu), ("mpc", mpc_fmu)):
        md = read_model_description(path)
        unzipdir = extract(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        slaves[name] = (s, unzipdir)
        variables[name] = {v.name: v for v in md.modelVariables}

    def setter(inst, name, text):
        s = slaves[inst][0]
        v = variables[inst][name]
        if v.type == "Real":
            s.setReal([v.valueReference], [float(text)])
        elif v.type in ("Integer", "Enumeration"):
            s.setInteger([v.valueReference], [int(text)])
        elif v.type == "Boolean":
            s.setBoolean([v.valueReference], [text == "true"])
        else:
            s.setString([v.valueReference], [text])

    wires = []
    for c in connections:
        a, b = c.split("=")
        ai, av = a.split(".", 1)
        bi, bv = b.split(".", 1)
        wires.append((ai, variables[ai][av].valueReference, bi, variables[bi][bv].valueReference))
    to_mpc = [w for w in wires if w[0] == "plant"]
    to_plant = [w for w in wires if w[0] == "mpc"]
    tracked = [(variables["plant"][n].valueReference, variables["mpc"][n + "_ref_active"].valueReference)
               for n in ("q1", "q2")]
    first_error = int(round(errors_from / step))
    out = []
    for sample_id, parameters in rows:
        for s, _ in slaves.values():
            s.reset()
            s.setupExperiment(startTime=0.0)
        for inst, name, text in settings:
            setter(inst, name, text)
        for (inst, name), text in parameters:
            setter(inst, name, text)
        for s, _ in slaves.values():
            s.enterInitializationMode()
            s.exitInitializationMode()
        plant, mpc = slaves["plant"][0], slaves["mpc"][0]
        sq = [0.0, 0.0]
        n = 0
        for k in range(n_steps + 1):
            t = k * step
            for _, avr, _, bvr in to_mpc:
                mpc.setReal([bvr], plant.getReal([avr]))
            for _, avr, _, bvr in to_plant:
                plant.setReal([bvr], mpc.getReal([avr]))
            if k >= first_error:
                for j, (yvr, rvr) in enumerate(tracked):
                    e = mpc.getReal([rvr])[0] - plant.getReal([yvr])[0]
                    sq[j] += e * e
                n += 1
            if k < n_steps:
                mpc.doStep(currentCommunicationPoint=t, communicationStepSize=step)
                plant.doStep(currentCommunicationPoint=t, communicationStepSize=step)
        out.append((sample_id, [math.sqrt(x / n) for x in sq]))
    for s, unzipdir in slaves.values():
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--fmpy-samples", type=int, help="samples of the fmpy pattern [default: --samples]")
    ap.add_argument("--write", action="store_true", help="replace the section in BENCHMARKS.md")
    args = ap.parse_args()
    import twolink.sweep
    from distributed import Client, LocalCluster

    cores = os.cpu_count() or 1
    work = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        subprocess.run([str(TWOLINK), "package", "--out-dir", str(work)], check=True, stdout=subprocess.DEVNULL)
        plant_fmu, mpc_fmu = work / "twolink_plant.fmu", work / "twolink_mpc.fmu"
        text = SPEC.read_text()
        text = re.sub(r"(?m)^samples = \d+", "samples = %d" % args.samples, text)
        text = 'plant = "twolink_plant.fmu"\nmpc = "twolink_mpc.fmu"\n' + text
        spec = work / "spec.toml"
        spec.write_text(text)
        rows = []

        local = work / "local.csv"
        t0 = time.perf_counter()
        subprocess.run([str(TWOLINK), "sweep", str(spec), "--out", str(local), "-q"], check=True,
                       stdout=subprocess.DEVNULL)
        t_local = time.perf_counter() - t0
        rows.append(("`twolink sweep` (%d threads)" % cores, args.samples, t_local, cores))

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        t_start = time.perf_counter() - t0
        try:
            out = work / "cluster.csv"
            t0 = time.perf_counter()
            twolink.sweep.run(spec, out, client, quiet=True)
            t_cluster = time.perf_counter() - t0
            identical = out.read_bytes() == local.read_bytes()
            rows.append(("`python -m twolink.sweep`, LocalCluster %d × 1 thread (table %s the local one)"
                         % (cores, "identical to" if identical else "DIFFERENT from"), args.samples, t_cluster, cores))

            plan = twolink.sweep.plan(spec, local)
            with open(local, newline="") as fh:
                table = list(csv.reader(fh))
            header, body = table[0], table[1:]
            pcols = [j for j, h in enumerate(header) if h.startswith(("plant.", "mpc.")) and j >= 2]
            rms_cols = [header.index("rms_error_q1"), header.index("rms_error_q2")]
            n_fmpy = args.fmpy_samples or args.samples
            samples = [(int(r[0]), [(tuple(header[j].split(".", 1)), r[j]) for j in pcols]) for r in body[:n_fmpy]]
            import dask.bag as db

            t0 = time.perf_counter()
            bag = db.from_sequence(samples, npartitions=cores * 8)
            results = bag.map_partitions(
                fmpy_partition, str(plant_fmu), str(mpc_fmu), [tuple(s) for s in plan["settings"]],
                plan["connections"], plan["step"], int(round(plan["duration"] / plan["step"])), 5.0,
            ).compute()
            t_fmpy = time.perf_counter() - t0
            worst = 0.0
            for sample_id, rms in results:
                for j, col in enumerate(rms_cols):
                    ref = float(body[sample_id][col])
                    worst = max(worst, abs(rms[j] - ref) / max(abs(ref), 1e-300))
            rows.append(("fmpy's dask pattern, same cluster (RMS errors within %.1e relative of the table's)" % worst,
                         n_fmpy, t_fmpy, cores))
        finally:
            client.close()
            cluster.close()
        lines = [
            "## Robustness sweeps",
            "",
            "`.venv/bin/python benches/sweep/bench_sweep.py --samples %d%s --write` (after `bash tests/setup.sh` "
            "and `cargo build --release`). Machine: %s at the end of the run. Spec: `examples/sweep_payload.toml` "
            "with samples = %d (15 s set-point loops of the carried plant + MPC pair, h = 0.05 s, 300 steps each), "
            "the FMU files `twolink package` writes given to all three; the LocalCluster has one single-threaded "
            "worker per core, its start-up (%.1f s) not counted. fmpy's pattern is its `parameter_variation.py` "
            "example's: a dask bag of the samples in %d partitions, one `FMU2Slave` per FMU and partition, "
            "`reset()` per sample, the master loop in Python; its RMS errors are compared with the table's."
            % (args.samples, " --fmpy-samples %d" % n_fmpy if n_fmpy != args.samples else "", machine(),
               args.samples, t_start, cores * 8),
            "",
            "| how | samples | wall time | runs/s | runs/s/core | vs `twolink sweep` |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        base = rows[0][1] / rows[0][2] / rows[0][3]
        for name, n, t, c in rows:
            per_core = n / t / c
            lines.append("| %s | %d | %.1f s | %.1f | %.1f | %.2f× |" % (name, n, t, n / t, per_core, per_core / base))
        section = "\n".join(lines) + "\n"
        print(section)
        if args.write:
            replace_section(section)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
