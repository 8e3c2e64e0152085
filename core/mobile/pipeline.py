"""The mobile-manipulator pipeline: cell → scenes → every candidate pose scored → sensor set →
plan.json (Stähr et al. 2014, algorithms 1 and 2).

:func:`plan_mobile` and :func:`evaluate_mobile` are what ``camplace plan`` / ``camplace
evaluate`` run for a cell file with a ``[mobile]`` table (:func:`camplace.mobile.cell.is_mobile_cell`);
they take the same ``progress(stage, done, total)`` callback (raise
:class:`camplace.errors.Cancelled` from it to stop) and raise :class:`camplace.errors.CellError`
for bad input.
"""

from __future__ import annotations

import math
import os
import resource
import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import CellError
from ..progress import report

#: Formats of a mobile plan.json / evaluation.json (docs/formats.md), in the family of
#: ``camplace.plan/1``; :func:`read_sensors` also reads files of the :data:`OLD_FORMATS`.
PLAN_FORMAT = "camplace.mobile-plan/1"
EVALUATION_FORMAT = "camplace.mobile-evaluation/1"
#: The first names of these two formats (the same fields), still read as sensors.
OLD_FORMATS = ("camplace-mobile-plan/1", "camplace-mobile-evaluation/1")


#: A scan estimated at this many seconds or more is announced through ``plan_mobile``'s ``notice``.
NOTICE_SECONDS = 300.0


@dataclass(frozen=True, eq=False)
class World:
    """The loaded cell: robot model, states, human states and the prepared scenes (without
    candidates)."""

    spec: object
    model: object
    states: object
    human_states: np.ndarray
    scenes: object


def _floor(grid) -> tuple:
    """A floor slab under the workspace, its top 1 mm below z = 0 so the lowest cell layer stays free."""
    import trimesh

    lo, hi = grid.origin_array, grid.max_corner
    box = trimesh.creation.box(extents=(hi[0] - lo[0] + 2.0, hi[1] - lo[1] + 2.0, 0.05))
    box.apply_translation(((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.001 - 0.025))
    return np.asarray(box.vertices, float), np.asarray(box.faces, np.int64)


def geometry_groups(states, static: bool) -> list:
    """Robot state ids grouped by their geometry in the robot frame: states with the same arm
    joints share occupancy, scene and distances (with ``static`` obstacles, which move relative
    to the platform, the base pose must match too)."""
    groups = {}
    for r in range(len(states)):
        key = tuple(np.round(states.joints[r], 9))
        if static:
            key += tuple(np.round(states.base[r], 9))
        groups.setdefault(key, []).append(r)
    return list(groups.values())


def mobile_counts(spec, candidates=None, scenes=None):
    """:class:`camplace.budget.MobileCounts` of a parsed mobile cell: the configurations and
    human cells of ``scenes`` when given, else every robot × human state pair with the human
    cells :func:`camplace.budget.human_cells_estimate` gives; the candidates' counts (0 without)."""
    from .. import budget
    from .human import body, human_states
    from .robot import robot_states

    states = robot_states(spec.mobile)
    groups = len(geometry_groups(states, bool(spec.static)))
    s = spec.sensors
    if scenes is not None:
        configs, bits = len(scenes.configs), scenes.n_bits
    else:
        configs = len(states) * len(human_states(spec.human))
        volume = sum(math.pi * c.radius ** 2 * (c.z1 - c.z0) for c in body(spec.human, (0.0, 0.0, 0.0)))
        bits = configs * budget.human_cells_estimate(volume, spec.grid.voxel_size)
    return budget.MobileCounts(
        cells=spec.grid.size, robot_states=len(states), groups=groups, configurations=configs, human_bits=bits,
        positions=candidates.positions if candidates is not None else 0,
        orientations=candidates.orientations if candidates is not None else 0,
        bundle_resolution=s.bundle_resolution, max_sensors=s.max_sensors, hfov_deg=s.hfov_deg, vfov_deg=s.vfov_deg,
        threads=spec.threads or os.cpu_count() or 1)


@dataclass(frozen=True)
class MobileInfo:
    """Sizes and estimates of a mobile cell, as ``camplace info`` prints them: states, candidate
    positions × orientations, the configurations and human cells the estimate assumes, the
    estimated peak memory (bytes) and its stage, the scan's estimated seconds with ``threads``."""

    robot_states: int
    human_states: int
    positions: int
    orientations: int
    configurations: int
    human_cells: int
    memory_bytes: int
    peak_stage: str
    memory_per_stage: dict
    scan_seconds: float
    threads: int


def mobile_info(spec) -> MobileInfo:
    """:class:`MobileInfo` of a parsed mobile cell (reads the URDF and its meshes, traces nothing)."""
    from .. import budget
    from .human import human_states
    from .mounts import candidates
    from .robot import load_robot, robot_states

    cand = candidates(load_robot(spec.mobile, spec.base_dir), spec.sensors.mount)
    counts = mobile_counts(spec, cand)
    memory = budget.mobile_memory(counts)
    stage = max(memory, key=memory.get)
    return MobileInfo(len(robot_states(spec.mobile)), len(human_states(spec.human)), cand.positions,
                      cand.orientations, counts.configurations, counts.human_bits, memory[stage], stage, memory,
                      budget.mobile_scan_seconds(counts), counts.threads)


def prepare_world(spec, progress=None, engine=None, model=None) -> World:
    """Robot states (FK), their occupancy R ∪ E, KSDF (eq. 19) and ray scenes; human cells and
    scenes per collision-free configuration (P_rh). ``model``: the loaded robot, when the
    caller has it already (else the URDF is loaded here)."""
    from .. import budget
    from ..cell.tables import static_mesh
    from ..cell.workcell import TriMesh
    from ..geometry.occupancy import static_occupancy
    from ..geometry.rays import RayEngine
    from ..geometry.transforms import apply
    from .danger import danger_fields
    from .human import body, human_cells, human_states, mesh, to_frame
    from .human_visibility import ConfigData, RobotStateData, Scenes, corners_of
    from .robot import (
        hazard_samples,
        link_poses,
        load_robot,
        robot_mesh_at,
        robot_states,
        world_to_robot,
    )

    t0 = time.perf_counter()
    engine = engine or RayEngine()
    model = model or load_robot(spec.mobile, spec.base_dir)
    states = robot_states(spec.mobile)
    hstates = human_states(spec.human)
    if len(states) * len(hstates) > budget.MOBILE_MAX_CONFIGURATIONS:
        raise CellError(f"mobile/human: {len(states)} robot x {len(hstates)} human states = "
                        f"{len(states) * len(hstates)} configurations; at most {budget.MOBILE_MAX_CONFIGURATIONS:,} "
                        f"(use a larger mobile.step or human.step)")
    poses = link_poses(model, states.joints)
    static_world = [static_mesh(s, spec.base_dir) for s in spec.static]
    grid = spec.grid
    centres = grid.flat_centers()
    samples = hazard_samples(model, states, spec.danger.resolution)
    timings = {"robot": time.perf_counter() - t0}
    t1 = time.perf_counter()
    # States whose robot-frame geometry is the same (same arm joints; the floor does not move
    # relative to the platform, other static obstacles do) share occupancy, scene and distances.
    group_list = geometry_groups(states, bool(static_world))
    built = {}
    ksdf = {}
    for g, members in enumerate(group_list):
        report(progress, "robot states", g, len(group_list))
        r0 = members[0]
        robot_parts = robot_mesh_at(model, poses, r0)
        to_robot = world_to_robot(states.base[r0])
        env_parts = [(apply(to_robot, m.vertices), m.faces) for m in static_world]
        if spec.floor:
            env_parts.append(_floor(grid))
        meshes = [TriMesh(f"part{i}", v, f) for i, (v, f) in enumerate(robot_parts + env_parts)]
        built[g] = (static_occupancy(grid, meshes).ravel(), engine.scene(robot_parts + env_parts))
        pts = samples[r0][0]
        fields = danger_fields(centres, pts, np.stack([samples[r][1] for r in members]), spec.danger,
                               min_distance=spec.danger.min_distance or grid.voxel_size / 2)
        for r, f in zip(members, fields):
            ksdf[r] = f
    group_of = {r: g for g, members in enumerate(group_list) for r in members}
    out_states = [RobotStateData(built[group_of[r]][0], ksdf[r], built[group_of[r]][1],
                                 {name: poses[name][r] for name in model.links}, group_of[r]) for r in range(len(states))]
    report(progress, "robot states", len(group_list), len(group_list))
    timings["robot_states"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    configs, skipped, offset = [], [], 0
    for r in range(len(states)):
        to_robot = world_to_robot(states.base[r])
        for h in range(len(hstates)):
            cyl = to_frame(body(spec.human, hstates[h]), to_robot)
            cells = human_cells(grid, cyl)
            if len(cells) == 0:
                skipped.append((r, h, "the human is outside the workspace"))
                continue
            if out_states[r].occupied[cells].any():
                skipped.append((r, h, "the human collides with the robot or the environment"))
                continue
            v, f = mesh(cyl)
            configs.append(ConfigData(r, h, cells, centres[cells], out_states[r].ksdf[cells], engine.scene([(v, f)]),
                                      corners_of(cyl), offset, cyl))
            offset += len(cells)
    timings["configurations"] = time.perf_counter() - t2
    if not configs:
        raise CellError("human: no configuration is left (every robot/human state pair collides or the human is "
                        "outside the workspace); move the human's path into the workspace, clear of the robot")
    per_state = np.bincount([c.robot for c in configs], minlength=len(states))
    weights = tuple(sum(per_state[r] * out_states[r].ksdf for r in members) for members in group_list)
    scenes = Scenes(grid=grid, centres=centres, near=spec.sensors.d_min, far=spec.sensors.d_max,
                    resolution=spec.sensors.bundle_resolution, directions=np.zeros((0, 3)), frustum=None,
                    states=tuple(out_states), configs=tuple(configs), skipped=tuple(skipped), candidates=None,
                    threads=spec.threads, timings=timings, groups=tuple(tuple(m) for m in group_list),
                    group_weights=weights)
    return World(spec, model, states, hstates, scenes)


def with_candidates(world: World, candidates) -> object:
    """The world's scenes with candidate positions/orientations, the bundle and its frustum index."""
    from .human_visibility import bundle_directions, frustum_index

    s = world.spec.sensors
    dirs = bundle_directions(s.bundle_resolution)
    fr = frustum_index(dirs, candidates.rotations, math.tan(math.radians(s.hfov_deg) / 2),
                       math.tan(math.radians(s.vfov_deg) / 2))
    return replace(world.scenes, directions=dirs, frustum=fr, candidates=candidates)


def _weights(spec, scenes) -> tuple:
    from .search import check_weights, default_w_hs

    bw = scenes.bit_weights
    min_h = float(bw.min()) if len(bw) else 1.0
    max_total = max(float(s.ksdf.sum()) for s in scenes.states)
    w_fa = spec.sensors.w_fa
    w_hs = spec.sensors.w_hs if spec.sensors.w_hs is not None else default_w_hs(w_fa, min_h, max_total)
    check_weights(w_hs, w_fa, min_h, max_total)
    return w_hs, w_fa


@dataclass(frozen=True, eq=False)
class MobileRun:
    """One run: the world, the scenes with candidates, the candidate table (None for an
    evaluation), the search result (or the evaluated rows), the chosen poses and summaries."""

    world: World
    scenes: object
    table: object
    result: object
    poses: tuple
    summary: dict
    references: dict
    weights: tuple
    timings: dict
    peak_rss_mb: float
    scan_cached: bool = False


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def search_input(scenes, table, w_hs: float, w_fa: float, cache: dict | None = None):
    """The :class:`camplace.mobile.search.SearchInput` of a scan's valid poses (rows of
    ``table.valid_index``): their human bits, FA, the exact union FA of a set and each pose's
    free cells (``fa_set``, kept for the 8,192 poses asked last). ``cache``: the pose-set cache
    shared with the plan's summaries."""
    from .human_visibility import pose_sets
    from .search import SearchInput

    cache = {} if cache is None else cache
    valid = table.valid_index
    hv = np.unpackbits(table.hv_bits, axis=1, count=scenes.n_bits).astype(bool)
    n_cells = scenes.cells

    def fa_union(rows):
        sets = [pose_sets(scenes, valid[r], cache, table) for r in rows]
        total = 0.0
        for j, cfg in enumerate(scenes.configs):
            m = np.zeros(n_cells, bool)
            for s in sets:
                m |= s.fa[j]
            total += float(scenes.states[cfg.robot].ksdf[m].sum())
        return total

    sets_cache = {}

    def fa_set(row):
        hit = sets_cache.get(row)
        if hit is None:
            ps = pose_sets(scenes, valid[row], cache, table)
            ids, ws = [], []
            for j, cfg in enumerate(scenes.configs):
                cells = np.flatnonzero(ps.fa[j])
                ids.append(cells + j * n_cells)
                ws.append(scenes.states[cfg.robot].ksdf[cells])
            hit = (np.concatenate(ids), np.concatenate(ws))
            if len(sets_cache) >= 8192:
                sets_cache.pop(next(iter(sets_cache)))
            sets_cache[row] = hit
        return hit

    norm = len(scenes.configs) * scenes.cells
    return SearchInput(hv, scenes.bit_weights, table.fa[valid], fa_union, w_hs, w_fa, norm, fa_set,
                       len(scenes.configs) * n_cells)


def plan_mobile(spec, progress=None, engine=None, cache=None, notice=None) -> MobileRun:
    """Algorithm 1 (every candidate pose, P_valid) and algorithm 2 (the sensor count raised
    until the human is fully visible) for a parsed mobile cell.

    Each stage is refused before it allocates when :mod:`camplace.budget`'s estimate is over
    ``planner.memory_limit_gb``. ``cache`` (a :class:`~camplace.io.cache.DiskCache`,
    :class:`~camplace.io.cache.MemoryCache` or None) keeps the candidate scan
    (:mod:`camplace.mobile.store`); ``progress(stage, done, total)`` may raise
    :class:`~camplace.errors.Cancelled`. ``notice(line)`` gets the scan's time estimate before a
    scan estimated at :data:`NOTICE_SECONDS` or more starts (not when the cache serves it)."""
    from .. import budget
    from .human_visibility import pose_sets, set_summary
    from .mounts import candidates as make_candidates
    from .robot import load_robot
    from .search import SearchResult, SensorSet, plan_sensors
    from .store import cached_scan

    t0 = time.perf_counter()
    model = load_robot(spec.mobile, spec.base_dir)
    cand = make_candidates(model, spec.sensors.mount)
    budget.check_mobile_stage("robot states", mobile_counts(spec, cand), spec.memory_limit_gb)
    world = prepare_world(spec, progress, engine, model=model)
    counts = mobile_counts(spec, cand, world.scenes)
    budget.check_mobile_stage("scan", counts, spec.memory_limit_gb)
    budget.check_mobile_stage("search", counts, spec.memory_limit_gb)
    t1 = time.perf_counter()
    scenes = with_candidates(world, cand)
    timings = dict(world.scenes.timings)
    timings["frustum_index"] = time.perf_counter() - t1
    w_hs, w_fa = _weights(spec, scenes)
    multi = spec.sensors.max_sensors > 1
    scan_s = budget.mobile_scan_seconds(counts)

    def before_scan():
        if notice is not None and scan_s >= NOTICE_SECONDS:
            notice(f"the candidate scan of {cand.positions} positions x {cand.orientations} orientations over "
                   f"{counts.configurations} configurations is estimated at {scan_s / 60:.0f} min with "
                   f"{counts.threads} threads (camplace info shows the estimate)")

    t2 = time.perf_counter()
    table, scan_cached = cached_scan(spec, world, scenes, multi, cache, progress, before_scan)
    timings["scan"] = time.perf_counter() - t2
    norm = len(scenes.configs) * scenes.cells
    valid = table.valid_index
    if len(valid) == 0:
        raise CellError("sensors: no candidate pose sees the human in any configuration (P_valid is empty); "
                        "add mount links or positions that face the human")
    cache = {}
    t3 = time.perf_counter()
    if multi:
        inp = search_input(scenes, table, w_hs, w_fa, cache)
        result = plan_sensors(inp, spec.sensors.max_sensors, seconds=spec.sensors.time_limit, progress=progress,
                              method=spec.sensors.search)
        chosen = tuple(int(valid[r]) for r in result.chosen.rows)
        for s in result.per_count:
            timings[f"search_{len(s.rows)}_sensors"] = s.seconds
    else:
        cost = (w_hs * table.hs[valid] - w_fa * table.fa[valid]) / norm
        best = int(np.lexsort((np.arange(len(valid)), cost))[0])
        hs_cells = None
        one = SensorSet((best,), float(cost[best]), float(table.hs[valid[best]]), float(table.fa[valid[best]]),
                        -1, True, "every pose scored")
        result = SearchResult((one,), (), one, "best single sensor (sensors.max_sensors = 1)", False)
        chosen = (int(valid[best]),)
        del hs_cells
    timings["search"] = time.perf_counter() - t3
    sets = [pose_sets(scenes, p, cache, table) for p in chosen]
    summary = set_summary(scenes, sets, w_hs, w_fa)
    refs = {}
    if not multi:
        cost = (w_hs * table.hs[valid] - w_fa * table.fa[valid]) / norm
        order = np.lexsort((np.arange(len(valid)), cost))
        for label, k in (("best", order[0]), ("median", order[len(order) // 2]), ("worst", order[-1])):
            refs[label] = (int(valid[k]), set_summary(scenes, [pose_sets(scenes, int(valid[k]), cache)], w_hs, w_fa))
        result = replace(result, full_visibility=all(r["HS"] == 0 for r in summary["configurations"]))
    timings["total"] = time.perf_counter() - t0
    return MobileRun(world, scenes, table, result, chosen, summary, refs, (w_hs, w_fa), timings, _peak_rss_mb(),
                     scan_cached)


def evaluate_mobile(spec, sensors, progress=None, engine=None) -> MobileRun:
    """Per configuration HV/HS/FA and the cost J of given sensors: ``sensors`` a list of
    (link, position (3,) m in the link frame, rotation (3, 3) in the link frame)."""
    from .. import budget
    from .human_visibility import pose_sets, set_summary
    from .mounts import Candidates

    t0 = time.perf_counter()
    if not sensors:
        raise CellError("--cameras: no sensors to evaluate")
    budget.check_mobile_stage("robot states", mobile_counts(spec), spec.memory_limit_gb)
    world = prepare_world(spec, progress, engine)
    for link, _, _ in sensors:
        if link not in world.model.meshes:
            raise CellError(f"--cameras: sensor mount link {link!r} is not a link of this robot; links: {list(world.model.links)}")
    k = len(sensors)
    cand = Candidates(np.asarray([s[0] for s in sensors]), np.asarray([s[1] for s in sensors], float),
                      np.zeros((k, 3)), np.asarray([s[2] for s in sensors], float), np.zeros((k, 3)))
    scenes = with_candidates(world, cand)
    w_hs, w_fa = _weights(spec, scenes)
    poses = tuple(i * k + i for i in range(k))
    sets = [pose_sets(scenes, p) for p in poses]
    summary = set_summary(scenes, sets, w_hs, w_fa)
    timings = dict(world.scenes.timings)
    timings["total"] = time.perf_counter() - t0
    return MobileRun(world, scenes, None, None, poses, summary, {}, (w_hs, w_fa), timings, _peak_rss_mb())


# ----------------------------------------------------------------------------- documents
def _mount(scenes, pose: int) -> dict:
    from ..cell.camera import matrix_to_quaternion

    cand = scenes.candidates
    p, o = divmod(int(pose), cand.orientations)
    rot = cand.rotations[o]
    roll = math.atan2(rot[2, 1], rot[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    return {"link": str(cand.link[p]), "position": [round(float(v), 9) for v in cand.points[p]],
            "rpy_deg": [round(math.degrees(a), 9) for a in (roll, pitch, yaw)],
            "quaternion_wxyz": [round(float(v), 12) for v in matrix_to_quaternion(rot)]}


def _sensor_entries(run: MobileRun) -> list:
    from .mounts import sensor_pose

    out = []
    st0 = run.scenes.states[0]
    cand = run.scenes.candidates
    for i, pose in enumerate(run.poses):
        p, o = divmod(int(pose), cand.orientations)
        mount = _mount(run.scenes, pose)
        cam = sensor_pose(st0.link_poses[mount["link"]], cand.points[p], cand.rotations[o])
        out.append({"name": f"sensor_{i + 1}", "mount": mount,
                    "robot_frame_at_first_state": {"position": list(cam.position), "forward": list(cam.forward),
                                                   "up": list(cam.up)}})
    return out


def _per_robot_state(summary: dict, w_hs: float, w_fa: float, cells: int) -> list:
    groups = {}
    for row in summary["configurations"]:
        groups.setdefault(row["robot_state"], []).append(row)
    out = []
    for r in sorted(groups):
        rows = groups[r]
        cost = sum(w_hs * x["HS_ksdf"] - w_fa * x["FA_ksdf"] for x in rows) / (len(rows) * cells)
        out.append({"robot_state": r, "configurations": len(rows), "cost": cost,
                    "human_seen_in": sum(1 for x in rows if x["HV"] > 0),
                    "fully_seen_in": sum(1 for x in rows if x["HS"] == 0)})
    return out


def _search_entry(s) -> dict:
    return {"sensors": len(s.rows), "cost": s.cost, "hs_cells": s.hs_cells, "hs_ksdf": s.hs_weight,
            "fa_ksdf": s.fa_weight, "proven_optimal": s.proven, "method": s.method, "note": s.note}


def _common(run: MobileRun, fmt: str) -> dict:

    spec = run.world.spec
    sc = run.scenes
    s = spec.sensors
    w_hs, w_fa = run.weights
    return {
        "format": fmt,
        "kind": "mobile",
        "cell": {"name": spec.name, "source": spec.source,
                 "workspace": {"origin": list(spec.grid.origin), "cell_size": spec.grid.voxel_size,
                               "shape": list(spec.grid.shape), "cells": sc.cells, "frame": "robot", "floor": spec.floor}},
        "sensor_model": {"hfov_deg": s.hfov_deg, "vfov_deg": s.vfov_deg, "width": s.width, "height": s.height,
                         "d_min": s.d_min, "d_max": s.d_max, "bundle_resolution": s.bundle_resolution},
        "settings": {"mount_links": list(s.mount.links), "sampling": s.mount.sampling, "spacing": s.mount.spacing,
                     "offset": s.mount.offset, "orientations_per_dof": s.mount.orientations_per_dof,
                     "max_sensors": s.max_sensors, "w_hs": w_hs, "w_fa": w_fa, "search": s.search,
                     "danger": {"k1": spec.danger.k1, "k2": spec.danger.k2, "gamma": spec.danger.gamma,
                                "resolution": spec.danger.resolution}},
        "robot_states": [{"time_s": float(t), "base": [float(run.world.states.base[i][0]), float(run.world.states.base[i][1]),
                                                       math.degrees(float(run.world.states.base[i][2]))],
                          "joints_deg": [math.degrees(float(v)) for v in run.world.states.joints[i]]}
                         for i, t in enumerate(run.world.states.times)],
        "human_states": [{"position": [float(h[0]), float(h[1])], "heading_deg": math.degrees(float(h[2]))}
                         for h in run.world.human_states],
        "configurations_used": len(sc.configs),
        "configurations_skipped": [{"robot_state": r, "human_state": h, "reason": why} for r, h, why in sc.skipped],
        "sensors": _sensor_entries(run),
        "cost": run.summary["cost"],
        "full_visibility": all(r["HS"] == 0 for r in run.summary["configurations"]),
        "configurations": run.summary["configurations"],
        "cost_per_robot_state": _per_robot_state(run.summary, w_hs, w_fa, sc.cells),
    }


def plan_document(run: MobileRun) -> dict:
    """plan.json of a mobile plan (docs/formats.md, "Mobile-manipulator plans")."""
    from ..io.export import versions

    doc = _common(run, PLAN_FORMAT)
    t = run.table
    res = run.result
    cand = run.scenes.candidates
    doc.update({
        "candidates": {"positions": cand.positions, "orientations": cand.orientations, "poses": cand.poses,
                       "valid_poses": int(t.valid.sum()), "p_valid_fraction": float(t.valid.mean())},
        "stop_reason": res.stop,
        "proven_optimal": bool(res.chosen.proven),
        "search": [_search_entry(s) for s in res.per_count],
        "greedy": [_search_entry(s) for s in res.greedy],
        "reference_poses": {label: {"mount": _mount(run.scenes, pose), "cost": summ["cost"],
                                    "cost_per_robot_state": _per_robot_state(summ, *run.weights, run.scenes.cells)}
                            for label, (pose, summ) in run.references.items()},
        "rays_cast": int(t.rays),
        "scan_from_cache": bool(run.scan_cached),
        "timings_s": {k: round(float(v), 3) for k, v in run.timings.items()},
        "peak_rss_mb": round(run.peak_rss_mb, 1),
        "versions": versions(),
    })
    return doc


def evaluation_document(run: MobileRun) -> dict:
    """evaluation.json of given sensors on a mobile cell."""
    from ..io.export import versions

    doc = _common(run, EVALUATION_FORMAT)
    doc["timings_s"] = {k: round(float(v), 3) for k, v in run.timings.items()}
    doc["versions"] = versions()
    return doc


def read_sensors(path) -> list:
    """Sensors from a mobile plan.json / evaluation.json: [(link, position (3,), rotation (3, 3))]."""
    import json
    from pathlib import Path

    from ..cell.camera import quaternion_to_matrix

    path = Path(path)
    if not path.is_file():
        raise CellError(f"--cameras {path}: no such file; give the plan.json of a mobile plan")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CellError(f"--cameras {path}: not a readable JSON file ({' '.join(str(exc).split())}); give a mobile plan.json") from None
    if not isinstance(doc, dict) or doc.get("format") not in (PLAN_FORMAT, EVALUATION_FORMAT) + OLD_FORMATS:
        raise CellError(f"--cameras {path}: not a mobile plan (format {doc.get('format') if isinstance(doc, dict) else None!r}); "
                        f"give the plan.json that camplace plan wrote for a mobile cell")
    out = []
    for i, s in enumerate(doc.get("sensors") or []):
        m = s.get("mount") if isinstance(s, dict) else None
        try:
            link = str(m["link"])
            pos = np.asarray(m["position"], float).reshape(3)
            rot = quaternion_to_matrix(np.asarray(m["quaternion_wxyz"], float).reshape(4))
        except (TypeError, KeyError, ValueError):
            raise CellError(f"--cameras {path}: sensors[{i}].mount needs link, position [3] and quaternion_wxyz [4]") from None
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rot))):
            raise CellError(f"--cameras {path}: sensors[{i}].mount has non-finite numbers")
        out.append((link, pos, rot))
    if not out:
        raise CellError(f"--cameras {path}: the file lists no sensors")
    return out
