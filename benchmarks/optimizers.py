"""Benchmark of the optimizers on the UR3 and Panda sample cells (docs/optimizers.md).

    .venv/bin/python benchmarks/optimizers.py [--cells ur3,panda] [--counts 1,2,3,4] [--exact-limit 120] [--cold]

For each cell (prepared once, through the disk cache) and camera count: coverage, selection
time, the upper bound and the single-failure coverage of paper-greedy, orientation-greedy,
local-search and exact (target 1.0, so every optimizer uses the full count). The greedy
optimizers are prefix-consistent, so orientation-greedy is run once at the largest count and
its prefixes give the smaller counts (its bound is then reported at the largest count only).
Results: benchmarks/results/optimizers.json.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

# As the command line does (camplace.cli): the planner's own threads, one BLAS thread each.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


ROOT = Path(__file__).resolve().parents[1]
CELLS = {"ur3": ROOT / "sample_scenes" / "ur3_cell" / "cell.toml", "panda": ROOT / "sample_scenes" / "panda_cell" / "cell.toml"}


def row(plan, k, extra=None):
    d = plan.details
    b = d.get("upper_bound") or {}
    out = {"k": k, "coverage": plan.coverage, "per_camera": [c.coverage for c in plan.cameras],
           "selection_s": plan.timings["selection"], "stop": str(plan.stop_reason),
           "bound": b.get("value"), "bound_kind": b.get("kind"), "within_pct": b.get("within_pct"),
           "bound_s": b.get("seconds"), "bound_over": b.get("over"), "single_failure": d.get("single_failure_coverage"),
           "details": {x: d[x] for x in ("search_seconds", "matrix_seconds", "solve_seconds", "status", "proven_optimal",
                                          "matrix", "orientations_per_position") if x in d}}
    out.update(extra or {})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", default="ur3,panda")
    ap.add_argument("--counts", default="1,2,3,4")
    ap.add_argument("--exact-limit", type=float, default=120.0)
    ap.add_argument("--optimizers", default="paper-greedy,orientation-greedy,local-search,exact")
    ap.add_argument("--exact-rows", type=int, default=2048,
                    help="rows of exact's pruned matrix (HiGHS needs ~150 bytes per matrix entry)")
    ap.add_argument("--memory-limit-gb", type=float, default=None,
                    help="planner.memory_limit_gb for the run (HiGHS gets half of it)")
    ap.add_argument("--cold", action="store_true",
                    help="also time one uncached prepare (the sight lines), to compare whole plans")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "optimizers.json")
    args = ap.parse_args()
    from camplace.io.cache import DiskCache
    from camplace.cell.cellfile import load_cell
    from camplace.errors import CellError
    from camplace.selection.optimizers import Exact, LocalSearch, OrientationGreedy, PaperGreedy
    from camplace.pipeline import default_cache_dir, importance_for, prepare_cell
    from camplace.stages import plan

    counts = [int(c) for c in args.counts.split(",")]
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    for name in args.cells.split(","):
        overrides = {"threads": 2}
        if args.memory_limit_gb:
            overrides["memory_limit_gb"] = args.memory_limit_gb
        cell = load_cell(CELLS[name], overrides)
        cold = None
        if args.cold:
            t0, c0 = time.perf_counter(), time.process_time()
            prepare_cell(cell, None)
            cold = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
            print(name, "cold prepare", cold, flush=True)
        t0 = time.perf_counter()
        prepared = prepare_cell(cell, DiskCache(default_cache_dir()))
        imp = importance_for(prepared)
        res = {"prepare_s": time.perf_counter() - t0, "cache": prepared.timings.get("cache"), "cold_prepare_s": cold,
               "candidates": int(len(prepared.candidates)), "support_pairs": prepared.support.pairs, "rows": []}
        print(name, "prepared", res["prepare_s"], flush=True)

        def run(opt, k):
            c0 = time.process_time()
            try:
                p = plan(prepared, imp, max_cameras=k, target_coverage=1.0, optimizer=opt)
            except CellError as exc:           # e.g. exact's memory refusal: recorded, not fatal
                res["rows"].append({"k": k, "optimizer": opt.name, "refused": str(exc)})
                print(name, opt.name, k, "refused:", exc, flush=True)
                return None
            # CPU seconds (both threads) as well as wall: the 2-core machine is shared, and the
            # CPU time is what stays comparable between runs made under different load.
            r = row(p, k, {"optimizer": opt.name, "selection_cpu_s": time.process_time() - c0,
                           "max_rows": getattr(opt, "max_rows", None)})
            res["rows"].append(r)
            print(name, opt.name, k, f"{100 * p.coverage:.3f}", f"{p.timings['selection']:.1f}s",
                  f"cpu {r['selection_cpu_s']:.1f}s", r["stop"],
                  r["bound"], r["within_pct"], r["single_failure"], flush=True)
            return p

        chosen = args.optimizers.split(",")
        if "paper-greedy" in chosen:
            for k in counts:
                run(PaperGreedy(), k)
        if "orientation-greedy" in chosen:
            og = run(OrientationGreedy(), max(counts))
            for i, c in enumerate(og.cameras[:-1] if og else []):
                res["rows"].append({"k": i + 1, "optimizer": "orientation-greedy", "coverage": c.coverage,
                                    "prefix": True})
        if "local-search" in chosen:
            for k in counts:
                run(LocalSearch(), k)
        if "exact" in chosen:
            for k in counts:
                run(Exact(time_limit=args.exact_limit, max_rows=args.exact_rows), k)
        results.setdefault(name, {}).update({x: v for x, v in res.items() if x != "rows"})
        results[name].setdefault("rows", [])
        # Rows of this run replace earlier rows of the same optimizer and count.
        done = {(r["optimizer"], r["k"]) for r in res["rows"]}
        results[name]["rows"] = [r for r in results[name]["rows"] if (r["optimizer"], r["k"]) not in done] + res["rows"]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
