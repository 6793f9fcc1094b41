"""A ``twolink sweep`` on a dask.distributed cluster::

    python -m twolink.sweep SPEC --out results.csv --scheduler tcp://HOST:8786
    python -m twolink.sweep SPEC --out results.csv --local-workers 4

The table is the one ``twolink sweep SPEC --out results.csv`` writes on one machine,
byte for byte: every row is a function of the spec, the build and the sample id only.

How it runs: ``twolink sweep --plan`` says which sample ids the table (or its journal)
lacks; they are cut into batches, one dask task each. A task writes the spec and the
files it names (relative paths; absolute ones must exist on the workers) into a
directory of the worker's temporary folder and runs ``twolink sweep --batch --ids …``
there, the same build of the CLI, whose rows are returned as text. The client streams
each finished batch into ``twolink sweep --collect``, which checks every row (the
fingerprint of its batch, its parameters the draws, a repeated sample the same row) and
appends it to the journal, so an interrupted client resumes where it stopped. A
worker that dies takes its running batch with it: the scheduler runs the batch again on
another worker (``retries``), and the collector keeps one row per sample.
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading

from . import executable

__all__ = ["plan", "make_bundle", "run_batch", "run", "main"]

#: Most sample ids one batch runs.
MAX_BATCH = 1000
#: Batches per worker thread when --batch-size is not given: small enough that a lost
#: batch costs little and the load balances, large enough that a batch's start-up (the
#: FMUs loaded once per batch) is negligible.
BATCHES_PER_THREAD = 8
#: Times the scheduler reruns a batch whose worker died or that failed.
RETRIES = 3


class SweepError(RuntimeError):
    """A ``twolink sweep`` step failed (its one-line message)."""


def _twolink(args, exe=None, **kwargs):
    exe = exe or executable()
    proc = subprocess.run(
        [exe, "sweep", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        encoding="utf-8",
        **kwargs,
    )
    if proc.returncode != 0:
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        raise SweepError(lines[-1] if lines else "twolink sweep exited with %d" % proc.returncode)
    return proc.stdout


def parse_ranges(text):
    """The ids of ``a-b,c,…``."""
    ids = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        a, _, b = part.partition("-")
        ids.extend(range(int(a), int(b or a) + 1))
    return ids


def format_ranges(ids):
    """``a-b,c,…`` for sorted ``ids``."""
    parts, i = [], 0
    while i < len(ids):
        j = i
        while j + 1 < len(ids) and ids[j + 1] == ids[j] + 1:
            j += 1
        parts.append(str(ids[i]) if i == j else "%d-%d" % (ids[i], ids[j]))
        i = j + 1
    return ",".join(parts)


def plan(spec, out, exe=None):
    """``twolink sweep SPEC --out OUT --plan``: fingerprint, samples, pending ids, files."""
    return json.loads(_twolink([str(spec), "--out", str(out), "--plan"], exe))


def make_bundle(spec, the_plan):
    """What a worker needs to run the spec: its text and the bytes of every file it
    names by a relative path, placed so that those paths resolve (a path that climbs
    with ``..`` puts the spec that many folders deep)."""
    spec = os.path.abspath(str(spec))
    depth = 0
    files = []
    for f in the_plan["files"]:
        written = f["written"]
        if os.path.isabs(written):
            continue
        parts = os.path.normpath(written).split(os.sep)
        climb = 0
        for p in parts:
            if p != "..":
                break
            climb += 1
        depth = max(depth, climb)
        with open(f["path"], "rb") as fh:
            files.append((written, fh.read()))
    with open(spec, "rb") as fh:
        spec_bytes = fh.read()
    return {
        "fingerprint": the_plan["fingerprint"],
        "spec_name": os.path.basename(spec),
        "spec": spec_bytes,
        "depth": depth,
        "files": files,
    }


_materialize_lock = threading.Lock()


def _bundle_root(fingerprint):
    return os.path.join(tempfile.gettempdir(), "twolink-sweep-%s-%d" % (fingerprint, os.getpid()))


def materialize(bundle):
    """The spec of ``bundle`` on this machine (written once per worker process)."""
    root = _bundle_root(bundle["fingerprint"])
    spec_dir = os.path.join(root, *(["d"] * bundle["depth"]))
    spec = os.path.join(spec_dir, bundle["spec_name"])
    with _materialize_lock:
        if os.path.isfile(spec):
            return spec
        staging = tempfile.mkdtemp(prefix="twolink-sweep-staging-")
        try:
            target_dir = os.path.join(staging, *(["d"] * bundle["depth"]))
            os.makedirs(target_dir, exist_ok=True)
            for written, data in bundle["files"]:
                path = os.path.normpath(os.path.join(target_dir, written))
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "wb") as fh:
                    fh.write(data)
            with open(os.path.join(target_dir, bundle["spec_name"]), "wb") as fh:
                fh.write(bundle["spec"])
            os.rename(staging, root)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return spec


def remove_bundle(fingerprint):
    """Remove this worker process's copy of the spec (after the sweep)."""
    shutil.rmtree(_bundle_root(fingerprint), ignore_errors=True)


def run_batch(bundle, ids, threads=1):
    """Run sample ids ``ids`` (``a-b,c``) of ``bundle`` on this worker: the batch's text
    (``twolink sweep --batch``: a header naming the fingerprint, the columns, a row per
    sample)."""
    spec = materialize(bundle)
    text = _twolink([spec, "--batch", "--ids", ids, "--threads", str(threads), "-q"])
    header = text.split("\n", 1)[0]
    if not header.endswith(" " + bundle["fingerprint"]):
        raise SweepError(
            "the worker's twolink ran another sweep (%s, the client's fingerprint is %s): "
            "install the same twolink build on every worker" % (header, bundle["fingerprint"])
        )
    return text


def batches(ids, size):
    return [ids[i : i + size] for i in range(0, len(ids), size)]


def run(spec, out, client, batch_size=None, threads_per_batch=1, report=None, on_batch=None, quiet=False):
    """Run the sweep of ``spec`` on ``client``'s cluster into table ``out`` (resuming
    its journal); ``on_batch(done, total)`` is called after every collected batch.
    Returns the plan it started from."""
    exe = executable()
    the_plan = plan(spec, out, exe)
    pending = parse_ranges(the_plan["pending"])
    collector = subprocess.Popen(
        [exe, "sweep", str(spec), "--out", str(out), "--collect", "-q"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        encoding="utf-8",
    )
    fingerprint = the_plan["fingerprint"]
    try:
        if pending:
            from distributed import as_completed

            bundle = make_bundle(spec, the_plan)
            [bundle_future] = client.scatter([bundle], broadcast=True, hash=False)
            slots = max(1, sum(client.nthreads().values()))
            size = batch_size or max(1, min(MAX_BATCH, math.ceil(len(pending) / (slots * BATCHES_PER_THREAD))))
            parts = batches(pending, size)
            futures = [
                client.submit(
                    run_batch,
                    bundle_future,
                    format_ranges(part),
                    threads_per_batch,
                    key="twolink-sweep-%s-%d-%d" % (fingerprint, part[0], part[-1]),
                    retries=RETRIES,
                    pure=False,
                )
                for part in parts
            ]
            if not quiet:
                print(
                    "sweep: %d of %d samples to run in %d batches on %d worker threads"
                    % (len(pending), the_plan["samples"], len(parts), slots),
                    file=sys.stderr,
                )
            for done, future in enumerate(as_completed(futures), 1):
                text = future.result()
                future.release()
                collector.stdin.write(text)
                collector.stdin.flush()
                if not quiet:
                    print("  sweep: %d/%d batches" % (done, len(parts)), file=sys.stderr)
                if on_batch is not None:
                    on_batch(done, len(parts))
            client.run(remove_bundle, fingerprint)
        stdout, stderr = collector.communicate()
    except BaseException:
        collector.kill()
        collector.wait()
        raise
    if collector.returncode != 0:
        lines = [line for line in stderr.splitlines() if line.strip()]
        raise SweepError(lines[-1] if lines else "twolink sweep --collect failed")
    if not quiet:
        sys.stdout.write(stdout)
    if report is not None:
        text = _twolink([str(spec), "--out", str(out), "--report", str(report), "-q"], exe)
        if not quiet:
            sys.stdout.write(text)
    return the_plan


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m twolink.sweep",
        description="Run a twolink sweep spec on a dask.distributed cluster into the table "
        "`twolink sweep SPEC --out OUT` writes (byte-identical), resumable.",
    )
    parser.add_argument("spec", help="the sweep spec (TOML)")
    parser.add_argument("--out", "-o", required=True, help="results table (CSV)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of the dask scheduler (tcp://HOST:PORT)")
    where.add_argument(
        "--local-workers",
        type=int,
        help="start a LocalCluster of this many single-threaded workers "
        "[default, without --scheduler: one per core]",
    )
    parser.add_argument("--batch-size", type=int, help="sample ids per task [default: about 8 tasks per worker thread]")
    parser.add_argument("--threads-per-batch", type=int, default=1, help="threads of each batch's twolink [default: 1]")
    parser.add_argument("--report", help="write the robustness report into this directory")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    for flag, value in (("--batch-size", args.batch_size), ("--threads-per-batch", args.threads_per_batch), ("--local-workers", args.local_workers)):
        if value is not None and value < 1:
            parser.error("%s %d: must be at least 1" % (flag, value))
    try:
        import distributed
    except ImportError:
        print(
            "error: python -m twolink.sweep needs dask.distributed: pip install 'twolink[dask]' "
            "(or 'dask[distributed]')",
            file=sys.stderr,
        )
        return 1
    cluster = None
    try:
        if args.scheduler:
            client = distributed.Client(args.scheduler)
        else:
            cluster = distributed.LocalCluster(
                n_workers=args.local_workers or os.cpu_count() or 1, threads_per_worker=1, dashboard_address=None
            )
            client = distributed.Client(cluster)
        with client:
            run(
                args.spec,
                args.out,
                client,
                batch_size=args.batch_size,
                threads_per_batch=args.threads_per_batch,
                report=args.report,
                quiet=args.quiet,
            )
    except (SweepError, OSError) as e:
        print("error: %s" % e, file=sys.stderr)
        return 1
    except Exception as e:  # a scheduler's or a worker's failure: one line, not a traceback
        print("error: %s: %s" % (type(e).__name__, " | ".join(str(e).splitlines())), file=sys.stderr)
        return 1
    finally:
        if cluster is not None:
            cluster.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
