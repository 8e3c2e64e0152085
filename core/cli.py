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
from .budget import check_dense, paper_seconds, sight_line_seconds, table_bytes
from .cache import prepare_with_cache
from .cellfile import load_cell
from .errors import Cancelled, CellError
from .export import importance_arrays, plan_document, read_camera_file, write_outputs
from .importance import support_radius
from .planner import candidate_positions, evaluate, importance_for, plan, prepare
from .progress import TerminalBar
from .workcell import VISIBILITY_METHODS


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "camplace"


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
    return load_cell(args.cell, overrides)


def _prepared(args, cell, bar):
    cache = None if args.no_cache else (args.cache_dir or default_cache_dir())
    return prepare_with_cache(cell, cache, bar)


def _print_cameras(result, out=None):
    out = out or sys.stdout
    print(f"{'camera':<22} {'position [m]':<26} {'gain':>8} {'coverage':>9}", file=out)
    for c in result.cameras:
        pos = ", ".join(f"{v:6.3f}" for v in c.pose.position)
        print(f"{c.name:<22} [{pos}] {100 * c.gain:7.2f}% {100 * c.coverage:8.2f}%", file=out)
    print(f"coverage c_rel = {100 * result.coverage:.2f}%  ({result.visibility} visibility, stop: {result.stop_reason})", file=out)


def cmd_plan(args, bar) -> int:
    cell = _cell(args, max_cameras=args.max_cameras, target_coverage=args.target_coverage)
    t0 = time.perf_counter()
    prepared = _prepared(args, cell, bar)
    imp = importance_for(prepared)
    result = plan(prepared, imp, progress=bar)
    result.timings["total"] = time.perf_counter() - t0
    write_outputs(args.out, {"plan.json": plan_document(cell, result),
                             "importance.npz": importance_arrays(cell, prepared.occupancy, imp)})
    if bar:
        bar.close()
    if not args.quiet:
        _print_cameras(result)
        print(f"wrote {args.out / 'plan.json'} and {args.out / 'importance.npz'} in {result.timings['total']:.1f} s")
    return 0


def cmd_evaluate(args, bar) -> int:
    cell = _cell(args)
    poses, names = read_camera_file(args.cameras)
    prepared = prepare(cell, bar, trace_candidates=False)
    result = evaluate(prepared, poses, names=names, progress=bar)
    if bar:
        bar.close()
    if args.out:
        write_outputs(args.out, {"evaluation.json": plan_document(cell, result, kind="evaluation")})
    if not args.quiet:
        _print_cameras(result)
    return 0


def cmd_info(args, bar) -> int:
    cell = _cell(args)
    radius = support_radius(cell.importance)
    dense = check_dense(cell.grid, cell.steps, radius, cell.planner.memory_limit_gb)
    candidates, owner = candidate_positions(cell)
    prepared = prepare(cell, bar, trace_candidates=False)
    if bar:
        bar.close()
    s = prepared.support
    max_step = int(max(s.offsets[1:] - s.offsets[:-1])) if s.steps else 0
    tris = sum(len(b.faces) for b in cell.hazards)
    threads = cell.planner.threads or (os.cpu_count() or 1)
    mem = dense + table_bytes(len(candidates), s.pairs, len(s.union), max_step, tris, cell.steps)
    print(f"cell            {cell.name}  ({cell.source})")
    print(f"grid            {cell.grid.shape[0]} x {cell.grid.shape[1]} x {cell.grid.shape[2]} = {cell.grid.size} voxels of {cell.grid.voxel_size} m")
    print(f"cycle           {cell.steps} steps over {cell.period:g} s (dt = {cell.dt:.3f} s)")
    print(f"hazard          {len(cell.hazards)} bodies, {tris} triangles; static: {len(cell.static)} meshes")
    for v, vol in enumerate(cell.mount_volumes):
        print(f"mount volume    {vol.name}: {int((owner == v).sum())} candidates at {vol.spacing} m")
    print(f"candidates      {len(candidates)}")
    print(f"support         {s.pairs} (step, voxel) pairs within {radius} m of the hazard, {len(s.union)} distinct voxels")
    print(f"camera          {cell.camera.name}: {cell.camera.hfov_deg}° x {cell.camera.vfov_deg}°, "
          f"{cell.camera.width}x{cell.camera.height}, {cell.camera.near}-{cell.camera.far} m")
    print(f"memory (est.)   {mem / 1e9:.2f} GB (limit {cell.planner.memory_limit_gb:g} GB)")
    est = sight_line_seconds(len(candidates), s.pairs, len(s.union), tris, cell.steps, threads)
    print(f"time (est.)     embree sight lines ≤ {est:.0f} s with {threads} threads")
    per = paper_seconds(1, cell.steps, cell.camera.width * cell.camera.height, cell.grid.shape)
    print(f"                paper visibility ≈ {per:.0f} s per camera pose; planning with it ≈ "
          f"{per * len(candidates) * cell.planner.max_cameras:.0f} s")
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
