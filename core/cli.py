"""The ``camplace`` command line: ``plan``, ``evaluate`` and ``info`` for a cell.toml.

Exit codes: 0 success, 2 bad input (one line on stderr naming the input, the problem and
the fix), 1 internal error (a bug: the traceback is printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from pathlib import Path

from . import __version__
from .cache import DiskCache
from .cellfile import load_cell
from .errors import Cancelled, CellError
from .export import read_camera_file, write_outputs
from .pipeline import cell_info, default_cache_dir, evaluate_cell, evaluation_files, notices, plan_cell, plan_files
from .planner import builtin_optimizers
from .progress import TerminalBar
from .workcell import VISIBILITY_METHODS


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="camplace", description="Plan depth cameras that watch a robot's work cycle "
                                 "(importance voxel map and greedy placement after Oščádal et al. 2023).")
    ap.add_argument("--version", action="version", version=f"camplace {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("cell", type=Path, help="cell.toml file")
        p.add_argument("--visibility", choices=VISIBILITY_METHODS, help="visibility method (default: the cell's, else embree)")
        p.add_argument("--threads", type=int, help="worker threads (default: one per core)")
        p.add_argument("--quiet", action="store_true", help="no progress bar, only errors")
        p.add_argument("--cache-dir", type=Path, default=None, help=f"sight-line cache (default {default_cache_dir()})")
        p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")

    p = sub.add_parser("plan", help="choose cameras greedily and write plan.json + importance.npz")
    common(p)
    p.add_argument("--max-cameras", type=int, help="camera limit (default: the cell's planner.max_cameras)")
    p.add_argument("--target-coverage", type=float, help="stop at this coverage, fraction 0..1")
    p.add_argument("--optimizer", choices=sorted(builtin_optimizers()), default="paper-greedy",
                   help="how cameras are chosen (default paper-greedy: greedy with devaluation, as the paper)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p = sub.add_parser("evaluate", help="coverage of given cameras (a plan.json or a JSON list of poses)")
    common(p)
    p.add_argument("--cameras", type=Path, required=True, help="plan.json or JSON list of poses")
    p.add_argument("--out", type=Path, help="also write evaluation.json here")
    p = sub.add_parser("info", help="grid size, steps, candidates and estimated memory and time")
    common(p)
    return ap


def _cell(args, **extra):
    overrides = {"visibility": args.visibility, "threads": args.threads}
    overrides.update(extra)
    cell = load_cell(args.cell, overrides)
    for notice in notices():
        print(f"camplace: warning: {notice}", file=sys.stderr)
    return cell


def _cache(args):
    return None if args.no_cache else DiskCache(args.cache_dir or default_cache_dir())


def _print_cameras(result, out=None):
    out = out or sys.stdout
    print(f"{'camera':<22} {'position [m]':<26} {'gain':>8} {'coverage':>9}", file=out)
    for c in result.cameras:
        pos = ", ".join(f"{v:6.3f}" for v in c.pose.position)
        print(f"{c.name:<22} [{pos}] {100 * c.gain:7.2f}% {100 * c.coverage:8.2f}%", file=out)
    print(f"coverage c_rel = {100 * result.coverage:.2f}%  ({result.visibility} visibility, stop: {result.stop_reason})", file=out)


def cmd_plan(args, bar) -> int:
    cell = _cell(args, max_cameras=args.max_cameras, target_coverage=args.target_coverage)
    run = plan_cell(cell, args.optimizer, cache=_cache(args), progress=bar)
    write_outputs(args.out, plan_files(run))
    if bar:
        bar.close()
    if not args.quiet:
        _print_cameras(run.plan)
        print(f"wrote {args.out / 'plan.json'} and {args.out / 'importance.npz'} in {run.plan.timings['total']:.1f} s")
    return 0


def cmd_evaluate(args, bar) -> int:
    cell = _cell(args)
    poses, names = read_camera_file(args.cameras)
    run = evaluate_cell(cell, poses, names, cache=_cache(args), progress=bar)
    if bar:
        bar.close()
    if args.out:
        write_outputs(args.out, evaluation_files(run))
    if not args.quiet:
        _print_cameras(run.plan)
    return 0


def cmd_info(args, bar) -> int:
    cell = _cell(args)
    info = cell_info(cell, cache=_cache(args), progress=bar)
    if bar:
        bar.close()
    g = info.grid_shape
    print(f"cell            {cell.name}  ({cell.source})")
    print(f"grid            {g[0]} x {g[1]} x {g[2]} = {g[0] * g[1] * g[2]} voxels of {info.voxel_size} m")
    print(f"cycle           {info.steps} steps over {info.period:g} s (dt = {cell.dt:.3f} s)")
    print(f"hazard          {info.hazard_bodies} bodies, {info.hazard_triangles} triangles; static: {info.static_meshes} meshes")
    for name, count, spacing in info.candidates_per_volume:
        print(f"mount volume    {name}: {count} candidates at {spacing} m")
    print(f"candidates      {info.candidates}")
    print(f"support         {info.support_pairs} (step, voxel) pairs within {info.support_radius} m of the hazard, "
          f"{info.support_voxels} distinct voxels")
    print(f"camera          {cell.camera.name}: {cell.camera.hfov_deg}° x {cell.camera.vfov_deg}°, "
          f"{cell.camera.width}x{cell.camera.height}, {cell.camera.near}-{cell.camera.far} m")
    print(f"memory (est.)   {info.memory_bytes / 1e9:.2f} GB peak (limit {info.memory_limit_gb:g} GB)")
    print(f"time (est.)     embree sight lines ≤ {info.sight_line_seconds:.0f} s with {info.threads} threads")
    per = info.paper_seconds_per_pose
    print(f"                paper visibility ≈ {per:.0f} s per camera pose; planning with it ≈ "
          f"{per * info.candidates * cell.planner.max_cameras:.0f} s")
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    bar = None if args.quiet or not sys.stderr.isatty() and os.environ.get("CAMPLACE_PROGRESS") != "1" else TerminalBar()
    try:
        return {"plan": cmd_plan, "evaluate": cmd_evaluate, "info": cmd_info}[args.command](args, bar)
    except CellError as exc:
        if bar:
            bar.close()
        print(f"camplace: error: {exc}", file=sys.stderr)
        return 2
    except (Cancelled, KeyboardInterrupt):
        if bar:
            bar.close()
        print("camplace: cancelled; nothing was written", file=sys.stderr)
        return 130
    except Exception:
        if bar:
            bar.close()
        traceback.print_exc()
        print("camplace: internal error (a bug); please report it with the traceback above", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
