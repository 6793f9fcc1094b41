"""Instructions per `Mpc::step` (and its parts) on bench_mpc.py's closed loop, counted by
valgrind's callgrind: deterministic, so it compares two builds on a shared or noisy
machine where wall times vary by more than the difference.

Usage: .venv/bin/python benches/mpc/callgrind_step.py [--steps N] [--exe PATH]
(default exe: target/release/examples/first_move, built if absent). Needs valgrind.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mpc import arm_model, model_json, settings, to_json_settings  # noqa: E402

# Inclusive counts of these functions, divided by the number of steps.
PARTS = {
    "Mpc::step": r"twolink_controller::controller::Mpc::step\b",
    "QP data (fill_qp_data)": r"Local>::fill_qp_data\b",
    "active-set solve": r"DualActiveSetQp::solve\b",
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--exe", type=Path)
    args = ap.parse_args()
    exe = args.exe
    if exe is None:
        target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
        exe = target / "release" / "examples" / "first_move"
        if not exe.exists():
            subprocess.run(["cargo", "build", "--release", "-p", "twolink-controller", "--example",
                            "first_move"], cwd=ROOT, check=True, capture_output=True)
    js = to_json_settings(settings())
    js["qp_solver"] = "active_set"
    problem = {"model": model_json(arm_model()), "settings": js,
               "closed_loop": {"steps": args.steps, "reference": [-1.3, 0.5],
                               "input_disturbance": [30.0, 5.0]}}
    with tempfile.TemporaryDirectory() as tmp:
        problem_path = Path(tmp) / "problem.json"
        problem_path.write_text(json.dumps(problem))
        out = Path(tmp) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        str(exe), str(problem_path)], check=True, capture_output=True)
        annotated = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)],
                                   check=True, capture_output=True, text=True).stdout
    print(f"instructions per sample, {args.steps} samples of the bench_mpc.py closed loop "
          f"(paper QP, soft bounds), {exe}")
    print("| part | instructions per sample |")
    print("| --- | ---: |")
    for label, pattern in PARTS.items():
        counts = [int(line.split()[0].replace(",", "")) for line in annotated.splitlines()
                  if re.search(pattern, line) and line.strip()[:1].isdigit()]
        if not counts:
            print(f"| {label} | not found |")
            continue
        print(f"| {label} | {max(counts) / args.steps:,.0f} |")


if __name__ == "__main__":
    main()
