"""CamPlace benchmarks on the sample UR3 cell (see README, Performance).

    python benchmarks/run.py [--cell CELL] [--skip SECTION ...] [--out benchmarks/results]

Sections (each timed in this one run, on this machine):
- ``plan``: cell file → plan.json for 3 cameras with no cache, broken down by stage: one
  ``camplace plan`` process, start-up included (target 15 s).
- ``replan``: the same after changing only importance parameters, and then the camera count,
  with a warm cache (target 1 s each).
- ``paper_vs_fast``: the planner's cameras evaluated with ``paper``, ``embree`` and ``voxel``
  visibility: time per (camera, step) and the coverage differences.
- ``threads``: sight-line tracing with 1 thread and with every core.
- ``orientations``: scoring 1 vs 16 orientations per candidate position from one table.
- ``scaling``: sight-line time against the number of traced rays (candidates × pairs).
- ``memory``: ``camplace info``'s peak-memory estimate against the measured peak resident
  memory of ``camplace plan`` (each in its own process, address space capped at ``AS_CAP``), on
  the test cell, the coarse and full UR3 cells, the Panda cell and the UR3 cell with a
  1.3 M-triangle tool mesh; met when the peak is within 1.5x of the estimate either way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from commands import cli_run  # noqa: E402  (benchmarks/commands.py, beside this script)

from camplace.cell.camera import look_at  # noqa: E402
from camplace.cell.cellfile import load_cell  # noqa: E402
from camplace.stages import evaluate, importance_for, plan, prepare  # noqa: E402
from camplace.visibility.sight_lines import occlusion_table  # noqa: E402


def timed(fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


#: Issue 13's targets: a cold UR3 plan in 15 s, a CLI re-plan in 1 s (issue 7's were 60 s and 5 s).
PLAN_TARGET_S = 15.0
REPLAN_TARGET_S = 1.0


def bench_plan(cell_path: Path, work: Path) -> dict:
    out_dir = work / "plan"
    wall, cpu = cli_run(["plan", cell_path, "--out", out_dir, "--no-cache", "--quiet"])
    doc = json.loads((out_dir / "plan.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "stages_s": doc["timings_s"], "coverage": [c["coverage"] for c in doc["cameras"]],
            "cameras": [c["candidate"] for c in doc["cameras"]] if all("candidate" in c for c in doc["cameras"]) else None,
            "target_s": PLAN_TARGET_S, "met": wall <= PLAN_TARGET_S}


def bench_replan(cell_path: Path, work: Path) -> dict:
    cache = work / "cache"
    args = ["plan", cell_path, "--cache-dir", cache, "--quiet"]
    cold, cold_cpu = cli_run(args + ["--out", work / "cold"])
    text = cell_path.read_text()
    changed = cell_path.parent / f".bench_replan_{os.getpid()}.toml"
    # Only importance parameters change: thresholds, weights and the access plane's reach.
    new = text.replace("l_d = 0.2", "l_d = 0.15").replace("w_v = 1.0", "w_v = 2.0").replace("l_max = 0.7", "l_max = 0.9")
    changed.write_text(new)
    try:
        warm, warm_cpu = cli_run(["plan", changed, "--cache-dir", cache, "--quiet", "--out", work / "warm"])
        fewer, fewer_cpu = cli_run(["plan", changed, "--cache-dir", cache, "--quiet", "--max-cameras", "2",
                                    "--out", work / "warm2"])
    finally:
        changed.unlink()
    doc = json.loads((work / "warm" / "plan.json").read_text())
    doc2 = json.loads((work / "warm2" / "plan.json").read_text())
    return {"cold_s": cold, "cold_cpu_s": cold_cpu, "replan_importance_s": warm, "replan_importance_cpu_s": warm_cpu,
            "replan_camera_count_s": fewer, "replan_camera_count_cpu_s": fewer_cpu,
            "cache": doc["timings_s"].get("cache"), "stages_s": doc["timings_s"], "stages_camera_count_s": doc2["timings_s"],
            "target_s": REPLAN_TARGET_S, "met": max(warm, fewer) <= REPLAN_TARGET_S}


def bench_paper_vs_fast(cell, prepared, result) -> dict:
    poses = [c.pose for c in result.cameras]
    steps = cell.steps
    # Importance is an input of the comparison, not part of either visibility method.
    imp = importance_for(prepared)
    # Cold: the 70 hazard BVHs are built inside; warm: they are kept from the first call, as
    # during planning where one BVH per step serves all 1,293 candidates.
    _, t_cold = timed(evaluate, prepared, poses, imp)
    fast, t_fast = timed(evaluate, prepared, poses, imp)
    paper_cell = dataclasses.replace(cell, planner=dataclasses.replace(cell.planner, visibility="paper"))
    pp = prepare(paper_cell, occupancy=prepared.occupancy)
    paper, t_paper = timed(evaluate, pp, poses, imp)
    voxel_cell = dataclasses.replace(cell, planner=dataclasses.replace(cell.planner, visibility="voxel"))
    vp = prepare(voxel_cell, occupancy=prepared.occupancy)
    _, t_voxel_cold = timed(evaluate, vp, poses, imp)
    voxel, t_voxel = timed(evaluate, vp, poses, imp)
    per_fast = t_fast / (len(poses) * steps)
    per_paper = t_paper / (len(poses) * steps)
    agree = float(np.mean(fast.seen == paper.seen))
    return {"cameras": len(poses), "steps": steps,
            "embree_s_per_camera_step": per_fast,
            "embree_cold_s_per_camera_step": t_cold / (len(poses) * steps), "paper_s_per_camera_step": per_paper,
            "ratio": per_paper / per_fast,
            "coverage_embree": [c.coverage for c in fast.cameras], "coverage_paper": [c.coverage for c in paper.cameras],
            "coverage_difference_pp": [100 * (a.coverage - b.coverage) for a, b in zip(fast.cameras, paper.cameras)],
            "pair_agreement": agree,
            "voxel_s_per_camera_step": t_voxel / (len(poses) * steps),
            "voxel_cold_s_per_camera_step": t_voxel_cold / (len(poses) * steps),
            "voxel_ratio": t_paper / t_voxel,
            "coverage_voxel": [c.coverage for c in voxel.cameras],
            "voxel_difference_pp": [100 * (a.coverage - b.coverage) for a, b in zip(voxel.cameras, paper.cameras)], "targets": {"ratio": 100.0, "difference_pp": 1.0},
            "met_embree": per_paper / per_fast >= 100 and all(abs(100 * (a.coverage - b.coverage)) <= 1.0
                                                              for a, b in zip(fast.cameras, paper.cameras)),
            "met_voxel": t_paper / t_voxel >= 100 and all(abs(100 * (a.coverage - b.coverage)) <= 1.0
                                                          for a, b in zip(voxel.cameras, paper.cameras))}


def bench_threads(cell, prepared) -> dict:
    cand = prepared.candidates[::4]
    out = {}
    for threads in (1, os.cpu_count() or 1):
        _, t = timed(occlusion_table, cell, prepared.support, cand, threads)
        out[f"{threads}_threads_s"] = t
    out["candidates"] = len(cand)
    out["speedup"] = out["1_threads_s"] / out[f"{os.cpu_count() or 1}_threads_s"]
    return out


def bench_orientations(cell, prepared) -> dict:
    """One orientation per candidate vs 16 (the centre of gravity and 15 jittered targets)."""
    imp = importance_for(prepared)
    weights = prepared.support.gather(imp.importance).astype(np.float64)
    rng = np.random.default_rng(0)
    centre = np.array([0.0, 0.0, 0.9])
    targets = [centre] + [centre + rng.uniform(-0.2, 0.2, 3) for _ in range(15)]
    sets = [[look_at(p, target) for p in prepared.candidates] for target in targets]
    _, t1 = timed(prepared.score, sets[:1], weights)
    _, t16 = timed(prepared.score, sets, weights)
    sight = prepared.timings["sight_lines"]
    return {"score_1_orientation_s": t1, "score_16_orientations_s": t16, "sight_lines_s": sight,
            "cost_16_vs_1_including_sight_lines": (sight + t16) / (sight + t1)}


def bench_scaling(cell, prepared) -> dict:
    rows = []
    for frac in (8, 4, 2, 1):
        cand = prepared.candidates[::frac]
        _, t = timed(occlusion_table, cell, prepared.support, cand)
        rows.append({"candidates": len(cand), "rays": int(len(cand) * (prepared.support.pairs + len(prepared.support.union))),
                     "seconds": t})
    for step_frac in (4, 2):
        sub = dataclasses.replace(cell, times=cell.times[::step_frac],
                                  hazards=tuple(dataclasses.replace(b, vertices=b.vertices[::step_frac]) for b in cell.hazards))
        ps = prepare(dataclasses.replace(sub, planner=dataclasses.replace(sub.planner, visibility="paper")))
        cand = prepared.candidates[::2]
        _, t = timed(occlusion_table, sub, ps.support, cand)
        rows.append({"candidates": len(cand), "steps": sub.steps, "rays": int(len(cand) * (ps.support.pairs + len(ps.support.union))),
                     "seconds": t})
    rays = np.array([r["rays"] for r in rows], float)
    secs = np.array([r["seconds"] for r in rows])
    slope, intercept = np.polyfit(rays, secs, 1)
    return {"rows": rows, "fit": {"seconds_per_mray": slope * 1e6, "intercept_s": intercept}}


#: Address-space cap (bytes) of every process the memory section starts, so a wrong estimate
#: fails that process instead of exhausting a shared machine (CAMPLACE_BENCH_AS_GB overrides).
AS_CAP = int(float(os.environ.get("CAMPLACE_BENCH_AS_GB", "13")) * 1e9)


def _capped(cmd) -> list:
    """``cmd`` under ``prlimit --as=AS_CAP`` (prlimit execs it: same process, same rusage). A
    preexec_fn would fork the benchmark itself first, and its pages would count in the child's peak."""
    prlimit = shutil.which("prlimit")
    return [prlimit, f"--as={AS_CAP}", *cmd] if prlimit else list(cmd)


#: Runs argv[2:] and writes "<exit code> <peak RSS in KiB>" of that child to the file argv[1].
_MEASURE = ("import os, sys\n"
            "pid = os.posix_spawn(sys.argv[2], sys.argv[2:], os.environ)\n"
            "_, status, usage = os.wait4(pid, 0)\n"
            "open(sys.argv[1], 'w').write(f'{os.waitstatus_to_exitcode(status)} {usage.ru_maxrss}')\n")


def _peak_rss(cmd) -> tuple:
    """(exit code, peak resident bytes, seconds) of one command in its own process (capped at AS_CAP).

    The command is started by a small wrapper process: a child's peak RSS (``ru_maxrss``) includes
    the memory of the process it was forked or spawned from, and this benchmark's own is large.
    """
    import subprocess

    t0 = time.perf_counter()
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as report:
        subprocess.run([sys.executable, "-S", "-c", _MEASURE, report.name, *_capped(cmd)],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        code, kib = Path(report.name).read_text().split()
    return int(code), int(kib) * 1024, time.perf_counter() - t0


def _estimate(cell: Path) -> float:
    import subprocess

    out = subprocess.run(_capped([sys.executable, "-m", "camplace", "info", str(cell), "--no-cache", "--quiet"]),
                         capture_output=True, text=True, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("memory (est.)"))
    return float(line.split()[2]) * 1e9


def _heavy_tool_cell(work: Path) -> Path:
    """The UR3 cell with its screwdriver replaced by a 1.3 M-triangle sphere mesh."""
    import trimesh

    scene = ROOT / "sample_scenes" / "ur3_cell"
    sphere = trimesh.creation.icosphere(subdivisions=8, radius=0.04)
    sphere.export(work / "heavy_tool.obj")
    text = (scene / "cell.toml").read_text()
    start = text.index("[[robot.tools]]")
    end = text.index("[[static]]")
    tool = ('[[robot.tools]]\nname = "heavy"\nlink = "tool0"\nshape = "mesh"\n'
            f'file = "{work / "heavy_tool.obj"}"\nposition = [0.0, 0.0, 0.05]\n\n')
    cell = scene / f".bench_heavy_{os.getpid()}.toml"
    # The default 8 GB limit refuses this cell; the benchmark measures what it needs.
    text = text[:start] + tool + text[end:]
    cell.write_text(text.replace("[planner]", "[planner]\nmemory_limit_gb = 22", 1))
    return cell


def bench_memory(work: Path) -> dict:
    scene = ROOT / "sample_scenes" / "ur3_cell"
    cases = {"arm2": ROOT / "tests" / "data" / "arm2_cell.toml", "ur3_coarse": scene / "cell_coarse.toml",
             "ur3": scene / "cell.toml", "panda": ROOT / "sample_scenes" / "panda_cell" / "cell.toml"}
    heavy = _heavy_tool_cell(work)
    cases["ur3_1M_triangle_tool"] = heavy
    rows = {}
    try:
        for name, cell in cases.items():
            estimate = _estimate(cell)
            code, peak, seconds = _peak_rss([sys.executable, "-m", "camplace", "plan", str(cell), "--no-cache", "--quiet",
                                             "--out", str(work / f"mem_{name}")])
            ratio = peak / estimate
            rows[name] = {"estimate_bytes": estimate, "peak_bytes": peak, "exit": code, "seconds": seconds,
                          "peak_over_estimate": ratio, "met": code == 0 and 1 / 1.5 <= ratio <= 1.5}
            print(f"memory {name}: estimate {estimate / 1e9:.2f} GB, peak {peak / 1e9:.2f} GB, "
                  f"{peak / estimate:.2f}x, {seconds:.0f} s", flush=True)
    finally:
        heavy.unlink(missing_ok=True)
    return {"cases": rows, "target": "estimate / 1.5 <= peak <= 1.5 x estimate", "as_cap_bytes": AS_CAP,
            "met": all(r["met"] for r in rows.values())}


def plot_scaling(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([r["rays"] / 1e6 for r in rows], [r["seconds"] for r in rows], "o")
    xs = np.linspace(0, max(r["rays"] for r in rows) / 1e6, 20)
    ax.plot(xs, result["fit"]["seconds_per_mray"] * xs + result["fit"]["intercept_s"], "-", label="linear fit")
    ax.set_xlabel("sight lines traced (millions, upper bound)")
    ax.set_ylabel("time (s)")
    ax.set_title("Sight-line table: time against work (UR3 cell)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cell", type=Path, default=ROOT / "sample_scenes" / "ur3_cell" / "cell.toml")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--skip", nargs="*", default=[], choices=["plan", "replan", "paper_vs_fast", "threads", "orientations", "scaling", "memory"])
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="camplace-bench-"))
    results = {"machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                           "python": platform.python_version(), "numpy": np.__version__},
               "cell": str(args.cell.relative_to(ROOT) if args.cell.is_relative_to(ROOT) else args.cell),
               "date": time.strftime("%Y-%m-%d")}
    try:
        if "plan" not in args.skip:
            # The load average says how far other work on the machine may have slowed the times.
            results["plan"] = dict(bench_plan(args.cell, work), load_average=os.getloadavg())
            print("plan:", json.dumps(results["plan"], indent=1), flush=True)
        if "replan" not in args.skip:
            results["replan"] = dict(bench_replan(args.cell, work), load_average=os.getloadavg())
            print("replan:", json.dumps(results["replan"], indent=1), flush=True)
        if "memory" not in args.skip:
            results["memory"] = bench_memory(work)
        later = {"paper_vs_fast", "threads", "orientations", "scaling"} - set(args.skip)
        if later:
            cell = load_cell(args.cell, {"max_cameras": 3, "target_coverage": 1.0})
            prepared = prepare(cell)   # no cache: the sight-line time is measured here
            result = plan(prepared, max_cameras=3, target_coverage=1.0)
        if "paper_vs_fast" not in args.skip:
            results["paper_vs_fast"] = bench_paper_vs_fast(cell, prepared, result)
            print("paper_vs_fast:", json.dumps(results["paper_vs_fast"], indent=1), flush=True)
        if "threads" not in args.skip:
            results["threads"] = bench_threads(cell, prepared)
            print("threads:", json.dumps(results["threads"], indent=1), flush=True)
        if "orientations" not in args.skip:
            results["orientations"] = bench_orientations(cell, prepared)
            print("orientations:", json.dumps(results["orientations"], indent=1), flush=True)
        if "scaling" not in args.skip:
            results["scaling"] = bench_scaling(cell, prepared)
            print("scaling:", json.dumps(results["scaling"], indent=1), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    args.out.mkdir(parents=True, exist_ok=True)
    latest = args.out / "latest.json"
    if args.skip and latest.is_file():
        # A partial run updates only the sections it measured; each of them records the machine
        # and date it was measured on, and the file's own machine/date stay those of the full run.
        merged = json.loads(latest.read_text())
        for key in set(results) - {"machine", "cell", "date"}:
            merged[key] = {**results[key], "machine": results["machine"], "date": results["date"]}
        results = merged
    latest.write_text(json.dumps(results, indent=2) + "\n")
    if "scaling" in results:
        plot_scaling(results["scaling"], args.out / "scaling.png")
    print(f"wrote {args.out / 'latest.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
