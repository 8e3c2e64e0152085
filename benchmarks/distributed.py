"""The UR3 sample cell planned on one machine and on local Dask clusters of 1 and 2 workers.

    python benchmarks/distributed.py [--cell CELL] [--workers 1 2] [--out benchmarks/results/distributed.json]

Each run plans 3 cameras with paper-greedy and no cache (the occupancy, support and sight-line
table are computed every time), in this order:

- ``one machine, 1 thread`` and ``one machine, 2 threads``: ``pipeline.plan_cell`` as
  ``camplace plan`` runs it (``planner.threads`` 1 and 2);
- ``local:N`` for each N: the local cluster ``camplace plan --scheduler local:N`` starts (N worker
  processes with one thread each; started before the timer, its start-up reported apart), ``DistributedVisibility``
  with the default shard layout and ``scoring="workers"``; then, on the same cluster and
  prepared cell, the selection alone again with ``scoring="workers"`` and ``"client"``.

Wall time (``time.perf_counter``) and CPU time — this process's and, for the clusters, every
worker process's, read with psutil before and after — are recorded beside the load average,
since the machine is shared. Every plan is checked against the first (same candidates,
coverage within 1e-9).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

# This file is called distributed.py: its folder (sys.path[0] when run as a script) would shadow
# the Dask package of the same name.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")     # as camplace's CLI does: the planner's threads are the parallelism

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

from camplace import pipeline  # noqa: E402
from camplace.cell.cellfile import load_cell  # noqa: E402
from camplace.visibility.distributed import DistributedVisibility, connect  # noqa: E402
from camplace.stages import plan  # noqa: E402
from camplace.visibility.method import visibility_method  # noqa: E402


def _cpu_self() -> float:
    t = os.times()
    return t.user + t.system


def _worker_cpu() -> float:
    import psutil

    t = psutil.Process().cpu_times()
    return t.user + t.system


def _commit() -> str:
    """HEAD's commit, and the core/ files that differ from it (other work in the shared tree)."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--name-only", "HEAD", "--", "core"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (f" + uncommitted {', '.join(dirty)}" if dirty else "")


def _summary(run, wall: float, cpu: float, load_before, extra=None) -> dict:
    p = run.plan
    out = {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
           "load_before": [round(x, 2) for x in load_before], "load_after": [round(x, 2) for x in os.getloadavg()],
           "cameras": [c.candidate for c in p.cameras], "coverage": p.coverage,
           "stages_s": {k: round(v, 2) for k, v in p.timings.items() if isinstance(v, float)}}
    out.update(extra or {})
    return out


def one_machine(cell_path: Path, threads: int) -> tuple:
    cell = load_cell(cell_path, {"threads": threads})
    load = os.getloadavg()
    w0, c0 = time.perf_counter(), _cpu_self()
    run = pipeline.plan_cell(cell, "paper-greedy")
    return run, _summary(run, time.perf_counter() - w0, _cpu_self() - c0, load)


def on_cluster(cell_path: Path, workers: int) -> tuple:
    t0 = time.perf_counter()
    # What `camplace plan --scheduler local:N` starts (core/visibility/distributed.py connect / local_cluster).
    with connect(f"local:{workers}") as client:
        startup = time.perf_counter() - t0
        cell = load_cell(cell_path, {})
        method = DistributedVisibility(client, visibility_method("embree"))
        load = os.getloadavg()
        per0 = client.run(_worker_cpu)
        w0, c0 = time.perf_counter(), _cpu_self()
        run = pipeline.plan_cell(cell, "paper-greedy", method=method)
        wall, cpu_client = time.perf_counter() - w0, _cpu_self() - c0
        per = {w: round(v - per0[w], 2) for w, v in client.run(_worker_cpu).items()}
        cpu_workers = sum(per.values())
        result = _summary(run, wall, cpu_client + cpu_workers, load, {
            "cpu_client_s": round(cpu_client, 2), "cpu_workers_s": round(cpu_workers, 2),
            # Each worker's share: on an idle machine with a core per worker, the trace's wall
            # time is about the largest share.
            "cpu_per_worker_s": sorted(per.values()),
            "cluster_startup_s": round(startup, 2), "workers": workers, "threads_per_worker": 1,
            "distributed_s": {k: round(v, 2) for k, v in method.timings.items()},
            "shards": len(method._held["layout"]) if method._held else None})
        # The selection alone on the same prepared cell: partial scores from the workers (the
        # shards are held already) against scoring on the client with the gathered table.
        selection = {}
        for scoring in ("workers", "client"):
            method.scoring = scoring
            w0, c0 = time.perf_counter(), _cpu_self()
            wc0 = sum(client.run(_worker_cpu).values())
            again = plan(run.prepared, run.importance)
            selection[scoring] = {"wall_s": round(time.perf_counter() - w0, 2),
                                  "cpu_client_s": round(_cpu_self() - c0, 2),
                                  "cpu_workers_s": round(sum(client.run(_worker_cpu).values()) - wc0, 2),
                                  "cameras": [c.candidate for c in again.cameras]}
        result["selection_only"] = selection
        return run, result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=Path, default=ROOT / "sample_scenes/ur3_cell/cell.toml")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/distributed.json")
    args = ap.parse_args(argv)
    import dask
    import distributed

    runs = {}
    for threads in (1, 2):
        _, runs[f"one machine, {threads} thread{'s' if threads > 1 else ''}"] = one_machine(args.cell, threads)
        print(json.dumps(runs, indent=1), flush=True)
    for n in args.workers:
        _, runs[f"local:{n}"] = on_cluster(args.cell, n)
        print(json.dumps(runs[f"local:{n}"], indent=1), flush=True)
    base = runs["one machine, 1 thread"]
    for name, r in runs.items():
        same = r["cameras"] == base["cameras"] and abs(r["coverage"] - base["coverage"]) <= 1e-9
        r["same_plan_as_one_machine"] = bool(same)
        for s in r.get("selection_only", {}).values():
            s["same_cameras"] = s["cameras"] == base["cameras"]
    doc = {
        "benchmark": "benchmarks/distributed.py", "cell": str(args.cell.relative_to(ROOT) if args.cell.is_absolute()
                                                               and ROOT in args.cell.parents else args.cell),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"), "machine": {
            "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "numpy": np.__version__, "dask": dask.__version__,
            "distributed": distributed.__version__},
        "commit": _commit(),
        "note": "shared machine: compare wall with the load averages; CPU s is client + workers",
        "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0 if all(r["same_plan_as_one_machine"] for r in runs.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
