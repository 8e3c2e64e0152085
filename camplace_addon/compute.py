# SPDX-License-Identifier: GPL-3.0-or-later
"""The core's computations for the add-on, runnable in a worker thread (no ``bpy`` here).

Every function goes through :mod:`core.pipeline` (the one pipeline the ``camplace`` command
line calls too) with the session cache :data:`CACHE`, a :class:`core.io.cache.MemoryCache` of the
last two geometries' prepared state (occupancy, support, sight-line table), keyed by
:func:`core.io.cache.geometry_key` — grid, the cycle's times, every hazard and static mesh at every
step, the candidates, the camera's far limit and the visibility method; not importance
parameters, access planes, worker zones, camera FOV, camera count or target.  Re-planning after
changing only those reuses the state and takes seconds; when larger L^d / L^v need a wider support
the occupancy is still reused.  Nothing is written to disk.  :func:`plan` also skips hashing an
unchanged geometry again and keeps the importance map across a camera-count change (see
docs/blender_addon.md, "Re-plan in memory").

The functions here take plain data (a Workcell, poses, names) and a ``progress`` callback, so an
operator binds them with all their inputs on the main thread and hands them to :class:`Job`.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..core import pipeline
from ..core.importance import support_radius
from ..core.selection.registry import optimizer_named
from ..core.stages import candidate_positions, importance_for, prepare
from ..core.stages import plan as planner_plan
from ..core.io.cache import MemoryCache, geometry_key
from ..core.errors import Cancelled
from .scene.colours import importance_shade

CACHE = MemoryCache(size=2)

#: The runs in flight in this Blender session, {operator label: Job}: the panel draws their
#: progress and the operators' poll refuses a second run meanwhile.  Filled and emptied by the
#: modal operators on the main thread only.
ACTIVE_JOBS = {}


def clear_cache() -> None:
    """Empty the session cache (and the kept importance map)."""
    CACHE.clear()
    _LAST.update(cell=None, key=None)
    with _IMPORTANCE_LOCK:
        _IMPORTANCE.update(key=None, occupancy=None, map=None)


#: Seconds of each stage of the last plan, for the console line and scripts/live_profile.py:
#: ``extract`` and ``write`` (main thread, set by the operator), ``prepare``, ``importance``,
#: ``selection`` (worker thread) and ``total`` (the worker's part).
LAST_TIMINGS = {}

# The last importance map and what it was computed from (see _importance_of).
_IMPORTANCE = {"key": None, "occupancy": None, "map": None}


def _importance_of(prepared):
    """:func:`core.stages.importance_for` of ``prepared``, reused while its inputs are the same.

    The importance map depends on the occupancy (kept by the session cache: the same object while
    the geometry is unchanged), the grid, the cycle's times, the importance parameters, access
    planes and worker zones — not on the camera, its count or the target — so a re-plan after a
    camera-count change skips it (UR3 sample: ~0.7 s of FFTs).  The occupancy is compared by
    identity and held here, so its id cannot be reused by another one.
    """
    cell = prepared.cell
    key = (id(prepared.occupancy), repr(cell.grid), np.asarray(cell.times, float).tobytes(), repr(cell.importance),
           repr(cell.access_planes), repr(cell.worker_zones))
    with _IMPORTANCE_LOCK:
        if _IMPORTANCE["key"] == key and _IMPORTANCE["occupancy"] is prepared.occupancy:
            return _IMPORTANCE["map"]
    imp = importance_for(prepared)
    with _IMPORTANCE_LOCK:
        _IMPORTANCE.update(key=key, occupancy=prepared.occupancy, map=imp)
    return imp


_IMPORTANCE_LOCK = threading.Lock()


# The cell and cache key of the last plan (see _prepare).
_LAST = {"cell": None, "key": None}


def _same_geometry(a, b) -> bool:
    """True when cells ``a`` and ``b`` agree in everything :func:`core.io.cache.geometry_key` covers.

    The hazards are compared by identity: :func:`.extract.extract_workcell` hands back the very
    HazardBody of the last extraction for a rigid hazard whose mesh and matrices at every sampled
    frame are unchanged, so the (T, V, 3) vertices need not be hashed again (UR3 sample: 197 MB of
    float64, ~0.2 s in geometry_key).  The rest is compared by value.
    """
    if len(a.hazards) != len(b.hazards) or any(x is not y for x, y in zip(a.hazards, b.hazards)):
        return False
    if a.grid != b.grid or not np.array_equal(a.times, b.times) or a.camera.far != b.camera.far:
        return False
    if a.planner.visibility != b.planner.visibility or len(a.static) != len(b.static):
        return False
    if any(not (np.array_equal(x.vertices, y.vertices) and np.array_equal(x.faces, y.faces))
           for x, y in zip(a.static, b.static)):
        return False
    return np.array_equal(candidate_positions(a)[0], candidate_positions(b)[0])


def _prepare(cell, progress):
    """:func:`core.pipeline.prepare_cell` (session cache, candidates traced) — without hashing the
    geometry again when it is the last plan's (:func:`_same_geometry`): the last plan's cache key
    is looked up instead, and a hit whose support is wide enough for the importance thresholds and
    that holds the candidates' table is used as prepare_cell uses it.  Anything else (a miss, an
    evicted entry, a wider support needed) goes through prepare_cell."""
    last_cell, key = _LAST["cell"], _LAST["key"]
    hit = CACHE.get(key) if last_cell is not None and _same_geometry(last_cell, cell) else None
    if hit is not None and hit.table is not None and hit.radius + 1e-12 >= support_radius(cell.importance):
        prepared = prepare(cell, progress, occupancy=hit.occupancy, table=hit.table, support=hit.support,
                           state=hit.state)
        prepared.timings["cache"] = "hit"
        return prepared
    prepared = pipeline.prepare_cell(cell, CACHE, progress, True)
    # the key prepare_cell stored the state under (it notes it in memo; hashed here otherwise)
    key = prepared.memo.get("geometry_key") or geometry_key(cell, prepared.candidates)
    _LAST.update(cell=cell, key=key)
    return prepared


def plan(cell, optimizer: str, progress=None):
    """:class:`core.pipeline.PlanRun` of a plan of ``cell`` with its planner settings.

    The steps of :func:`core.pipeline.plan_cell` (prepare through the session cache, importance,
    selection), with the geometry check of :func:`_prepare` and the importance map kept between
    runs (:func:`_importance_of`): a re-plan after a camera-count or importance change repeats
    neither the scene's extraction, the cache key nor (count change) the importance map.
    """
    t0 = time.perf_counter()
    opt = optimizer_named(optimizer)
    prepared = _prepare(cell, progress)
    t1 = time.perf_counter()
    imp = _importance_of(prepared)
    t2 = time.perf_counter()
    result = planner_plan(prepared, imp, progress=progress, optimizer=opt)
    t3 = time.perf_counter()
    result.timings["total"] = t3 - t0
    LAST_TIMINGS.update(prepare=t1 - t0, importance=t2 - t1, selection=t3 - t2, total=t3 - t0)
    return pipeline.PlanRun(cell, prepared, imp, result)


def evaluate(cell, poses, names, progress=None):
    """:class:`core.pipeline.PlanRun` with the coverage of given poses, as ``camplace evaluate``."""
    return pipeline.evaluate_cell(cell, poses, names, cache=CACHE, progress=progress)


def importance(cell, progress=None):
    """The importance map (:class:`core.importance.ImportanceMap`) of ``cell``; no sight lines are traced."""
    return pipeline.importance_cell(cell, CACHE, progress)[1]


def importance_voxels(cell, step: int, progress=None):
    """(flat voxel indices, √-scaled colour positions 0..1) with importance > 0 at ``step``."""
    k = importance(cell, progress).importance
    flat = np.flatnonzero(k[step].reshape(-1) > 0)
    return flat, importance_shade(k[step].reshape(-1)[flat], float(k.max()))


def coverage_voxels(cell, poses, names, step: int, progress=None):
    """(flat voxel indices, seen bool) of the voxels with importance > 0 at ``step``."""
    run = evaluate(cell, poses, names, progress)
    support = run.prepared.support
    sl = support.step_slice(step)
    weights = support.gather(run.importance.importance)[sl]
    keep = weights > 0   # voxels that matter at this step
    return support.voxels[sl][keep], run.plan.seen[sl][keep]


class Job:
    """A computation in a worker thread with progress and cancellation.

    ``fn(progress)`` runs in the thread — it must be bound with all its inputs beforehand and never
    touch ``bpy``; ``progress(stage, done, total)`` raises ``core.errors.Cancelled`` once
    :meth:`cancel` was called.  After :attr:`done` the outcome is in :attr:`result` or
    :attr:`error` (an exception instance).
    """

    def __init__(self, fn):
        self.fn = fn
        self.stage, self.fraction = "starting", 0.0
        self.result, self.error = None, None
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camplace-job", daemon=True)

    def start(self):
        self._thread.start()
        return self

    def progress(self, stage, done, total):
        if self._cancel.is_set():
            raise Cancelled()
        self.stage = stage
        self.fraction = done / total if total else 1.0

    def _run(self):
        try:
            self.result = self.fn(self.progress)
        except BaseException as exc:   # reported on the main thread
            self.error = exc

    def cancel(self):
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def join(self, timeout=None):
        self._thread.join(timeout)
        return self
