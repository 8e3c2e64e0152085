"""``camplace plan|evaluate|info`` for a mobile-manipulator cell (a cell file with ``[mobile]``).

:mod:`camplace.cli` hands such a file here; the exit codes, the progress bar, cancellation and
the atomic output set are the CLI's own (``write`` is its ``write_outputs``).
"""

from __future__ import annotations

import sys

from ..errors import CellError


def _refuse(args, names) -> None:
    """One line for a command-line option that has no meaning for a mobile cell."""
    for option, attr, default in names:
        value = getattr(args, attr, default)
        if value not in (default, None):
            raise CellError(f"{option}: does not apply to a mobile-manipulator cell ({args.cell} has [mobile]); "
                            f"leave it out (the sensor search is set in [sensors])")


def _spec(args):
    from .cell import parse_mobile_cell

    return parse_mobile_cell(args.cell, {"threads": getattr(args, "threads", None),
                                         "max_sensors": getattr(args, "max_cameras", None)})


def _print_summary(doc, out=None) -> None:
    out = out or sys.stdout
    print(f"{'sensor':<10} {'link':<16} {'position in link frame [m]':<30} rpy [deg]", file=out)
    for s in doc["sensors"]:
        m = s["mount"]
        pos = ", ".join(f"{v:6.3f}" for v in m["position"])
        rpy = ", ".join(f"{v:7.1f}" for v in m["rpy_deg"])
        print(f"{s['name']:<10} {m['link']:<16} [{pos}]  [{rpy}]", file=out)
    rows = doc["configurations"]
    seen = sum(1 for r in rows if r["HS"] == 0)
    print(f"cost J = {doc['cost']:.6g}; human fully seen in {seen} of {len(rows)} configurations", file=out)


def plan(args, bar, write, cache=None) -> int:
    """``camplace plan`` for a mobile cell: writes plan.json (docs/formats.md). ``cache``: the
    CLI's disk cache (or None), which keeps the candidate scan."""
    from .pipeline import plan_document, plan_mobile

    _refuse(args, [("--visibility", "visibility", None), ("--optimizer", "optimizer", None),
                   ("--min-cameras", "min_cameras", False), ("--redundancy", "redundancy", 1),
                   ("--target-coverage", "target_coverage", None)])
    run = plan_mobile(_spec(args), progress=bar, cache=cache,
                      notice=None if args.quiet else lambda line: print(f"{chr(10) if bar else ''}note: {line}",
                                                                        file=sys.stderr))
    doc = plan_document(run)
    write(args.out, {"plan.json": doc})
    if bar:
        bar.close()
    if not args.quiet:
        c = doc["candidates"]
        print(f"candidates: {c['positions']} positions x {c['orientations']} orientations = {c['poses']} poses; "
              f"P_valid {c['valid_poses']} ({100 * c['p_valid_fraction']:.2f} %)")
        _print_summary(doc)
        for s in doc["search"]:
            took = doc["timings_s"].get(f"search_{s['sensors']}_sensors")
            # -1: one sensor chosen from the scan's per-pose sums, its shadowed cells not counted
            shadowed = "shadowed human cells not counted" if s["hs_cells"] < 0 else \
                f"{s['hs_cells']} human cells shadowed"
            print(f"  {s['sensors']} sensor(s): J = {s['cost']:.6g}, {shadowed}, "
                  f"{'proven optimal' if s['proven_optimal'] else 'not proven optimal'} ({s['method']}"
                  f"{'' if took is None else f', {took:.1f} s'}{'; ' + s['note'] if s['note'] else ''})")
        print(f"stop: {doc['stop_reason']}")
        scan = "the scan read from the cache" if doc["scan_from_cache"] else f"{doc['rays_cast']} rays"
        print(f"wrote {args.out / 'plan.json'} in {doc['timings_s']['total']:.1f} s ({scan})")
    return 0


def evaluate(args, bar, write) -> int:
    """``camplace evaluate`` for a mobile cell: the sensors of a mobile plan.json, per configuration."""
    from .pipeline import evaluate_mobile, evaluation_document, read_sensors

    _refuse(args, [("--visibility", "visibility", None)])
    spec = _spec(args)
    sensors = read_sensors(args.cameras)
    run = evaluate_mobile(spec, sensors, progress=bar)
    doc = evaluation_document(run)
    if bar:
        bar.close()
    if args.out:
        write(args.out, {"evaluation.json": doc})
    if not args.quiet:
        _print_summary(doc)
    return 0


def _duration(seconds: float) -> str:
    """Seconds as a short reading: '45 s', '12 min', '3.2 h'."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def info(args, bar) -> int:
    """``camplace info`` for a mobile cell: sizes and the estimated peak memory and scan time
    (:func:`camplace.mobile.pipeline.mobile_info`), without tracing anything."""
    from .pipeline import mobile_info

    spec = _spec(args)
    i = mobile_info(spec)
    g = spec.grid.shape
    s = spec.sensors
    res = s.bundle_resolution
    print(f"cell            {spec.name}  ({spec.source})  [mobile manipulator]")
    print(f"workspace       {g[0]} x {g[1]} x {g[2]} = {spec.grid.size} cells of {spec.grid.voxel_size} m (robot frame)")
    print(f"states          {i.robot_states} robot x {i.human_states} human = {i.robot_states * i.human_states} "
          f"configurations (before collisions are removed)")
    print(f"candidates      {i.positions} positions x {i.orientations} orientations = {i.positions * i.orientations} "
          f"poses on {list(s.mount.links)}")
    print(f"ray bundle      6 x {res}^2 = {6 * res * res} rays per position and robot geometry (states with the same "
          f"arm joints share one)")
    print(f"sensor          {s.hfov_deg}° x {s.vfov_deg}°, {s.width}x{s.height}, {s.d_min}-{s.d_max} m; "
          f"up to {s.max_sensors} sensors")
    print(f"memory (est.)   {i.memory_bytes / 1e9:.2f} GB peak in the {i.peak_stage} stage (limit {spec.memory_limit_gb:g} "
          f"GB; {i.human_cells} human cells estimated over {i.configurations} configurations)")
    print(f"time (est.)     candidate scan ≈ {_duration(i.scan_seconds)} with {i.threads} threads; the sensor search "
          f"is limited to sensors.time_limit = {s.time_limit:g} s per sensor count")
    if i.memory_bytes > spec.memory_limit_gb * 1e9:
        print(f"warning         the plan would be refused: {i.peak_stage} stage over planner.memory_limit_gb")
    return 0
