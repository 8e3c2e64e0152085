"""Benchmark of the mobile-manipulator planner (Stähr et al. 2014) on the sample cells (docs/mobile_manipulator.md).

    nice .venv/bin/python benchmarks/mobile.py [--scenarios 1,2] [--scaling] [--threads N]

Scenario 1 (sample_scenes/mobile_manipulator/cell.toml): one robot and one human position, the
smallest sensor set that sees the whole human. Scenario 2 (scenario2.toml): 16 robot x 9 human
positions, the best single sensor and its cost per robot position. Each runs end to end through
:func:`camplace.mobile.pipeline.plan_mobile` (what ``camplace plan`` runs) in a fresh process, and
records the time per stage, rays cast, peak resident memory, the result and the paper's numbers
beside it. ``--scaling`` also times the candidate scan alone for subsets of positions, of
orientations and of configurations (scenario 2's cell), to show how the time grows.
Results: benchmarks/results/mobile.json (merged into an existing file, per scenario).

Timings on the shared 2-core machine are noisy (other work runs beside it); the file records
the load average at the start of each run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_scenes" / "mobile_manipulator"
CELLS = {"1": SAMPLE / "cell.toml", "2": SAMPLE / "scenario2.toml"}
RESULTS = ROOT / "benchmarks" / "results" / "mobile.json"
PAPER = {
    "1": {"positions": 2590, "poses": 2_590_000, "p_valid_fraction": 0.1071, "sensors": 2, "seconds": 176.0,
          "device": "NVIDIA GTX 670 (CUDA), Xeon W3680"},
    "2": {"robot_positions": 16, "human_positions": 9, "configurations": 143, "poses": 2_590_000, "seconds": 366.0,
          "device": "NVIDIA GTX 670 (CUDA), Xeon W3680"},
}


def _one(scenario: str, threads: int | None) -> dict:
    """Run one scenario in this process (called in a child process, so peak memory is its own)."""
    from camplace.mobile.cell import parse_mobile_cell
    from camplace.mobile.pipeline import plan_document, plan_mobile

    spec = parse_mobile_cell(CELLS[scenario], {"threads": threads})
    t0 = time.perf_counter()
    run = plan_mobile(spec)
    wall = time.perf_counter() - t0
    doc = plan_document(run)
    out = {k: doc[k] for k in ("candidates", "stop_reason", "proven_optimal", "cost", "full_visibility", "search",
                               "configurations_used", "rays_cast", "timings_s", "peak_rss_mb")}
    out["configurations_skipped"] = len(doc["configurations_skipped"])
    out["sensors"] = [s["mount"] for s in doc["sensors"]]
    out["cost_per_robot_state"] = doc["cost_per_robot_state"]
    out["reference_poses"] = {k: {"mount": v["mount"], "cost": v["cost"],
                                  "cost_per_robot_state": [r["cost"] for r in v["cost_per_robot_state"]]}
                              for k, v in doc["reference_poses"].items()}
    out["configurations"] = doc["configurations"] if len(doc["configurations"]) <= 4 else None
    out["wall_s"] = wall
    use = resource.getrusage(resource.RUSAGE_SELF)
    out["cpu_s"] = use.ru_utime + use.ru_stime          # all threads; the work, whatever the load
    out["threads"] = spec.threads or os.cpu_count()
    out["rays_per_second"] = doc["rays_cast"] / max(doc["timings_s"]["scan"], 1e-9)
    return out


def _scaling(threads: int | None) -> dict:
    """Scan time (s) for subsets of positions, orientations and configurations of scenario 2's cell."""
    from dataclasses import replace

    import numpy as np
    from camplace.mobile.human_visibility import scan
    from camplace.mobile.cell import parse_mobile_cell
    from camplace.mobile.pipeline import prepare_world, with_candidates
    from camplace.mobile.mounts import Candidates, candidates, orientation_set

    spec = parse_mobile_cell(CELLS["2"], {"threads": threads})
    world = prepare_world(spec)
    full = candidates(world.model, spec.sensors.mount)
    rng = np.random.default_rng(0)
    pick = np.sort(rng.choice(full.positions, 400, replace=False))

    def subset(idx, per_dof=None):
        rot, rpy = (full.rotations, full.rpy) if per_dof is None else orientation_set(per_dof)
        return Candidates(full.link[idx], full.points[idx], full.normals[idx], rot, rpy)

    def timed(cand, configs=None):
        sc = with_candidates(world, cand)
        if configs is not None:
            keep = sc.configs[:configs]
            offsets = np.cumsum([0] + [len(c.cells) for c in keep[:-1]])
            keep = tuple(replace(c, bit_offset=int(o)) for c, o in zip(keep, offsets))
            sc = replace(sc, configs=keep)
        t, c = time.perf_counter(), time.process_time()
        table = scan(sc, keep_bits=False)
        return {"seconds": time.perf_counter() - t, "cpu_s": time.process_time() - c, "rays": table.rays,
                "poses": cand.poses}

    out = {"positions": [], "orientations": [], "configurations": []}
    for n in (50, 100, 200, 400):
        out["positions"].append({"positions": n, **timed(subset(pick[:n]), configs=9)})
    for per_dof in (4, 7, 10):
        c = subset(pick[:100], per_dof)
        out["orientations"].append({"per_dof": per_dof, "orientations": c.orientations, **timed(c, configs=9)})
    for n_cfg in (1, 9, 36, len(world.scenes.configs)):
        out["configurations"].append({"configurations": n_cfg, **timed(subset(pick[:50]), configs=n_cfg)})
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="1,2")
    ap.add_argument("--scaling", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        result = _scaling(args.threads) if args.child == "scaling" else _one(args.child, args.threads)
        print(json.dumps(result))
        return 0
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    jobs = [s for s in args.scenarios.split(",") if s] + (["scaling"] if args.scaling else [])
    for job in jobs:
        load = os.getloadavg()[0]
        cmd = [sys.executable, __file__, "--child", job] + (["--threads", str(args.threads)] if args.threads else [])
        t0 = time.perf_counter()
        # As the command line does (core/cli.py): one BLAS thread, so its threads do not spin
        # against the scan's worker threads.
        env = dict(os.environ)
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
        proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        entry = json.loads(proc.stdout.strip().splitlines()[-1])
        entry["process_s"] = time.perf_counter() - t0
        entry["load_average_at_start"] = load
        entry["measured"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        if job in PAPER:
            entry["paper"] = PAPER[job]
        results[f"scenario_{job}" if job != "scaling" else "scaling"] = entry
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(results, indent=1) + "\n")
        print(f"{job}: {entry.get('wall_s', entry.get('process_s')):.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
