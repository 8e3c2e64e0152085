# SPDX-License-Identifier: GPL-3.0-or-later
"""The core's computations for the add-on, runnable in a worker thread (no ``bpy`` here).

Session cache: the geometry-derived :class:`core.planner.Prepared` state (occupancy, support,
candidates and the sight-line table) of the last few cells is kept in memory for the Blender
session, keyed by ``core.cache.geometry_key(cell, candidates, 0)`` plus the visibility method.
The key covers the grid, the cycle's times, every hazard and static mesh at every step, the
candidates and the camera's far limit — not importance parameters, access planes, worker zones,
camera FOV, camera count or target.  Re-planning after changing only those reuses the state and
takes seconds; when larger L^d / L^v need a wider support the occupancy is still reused and only
the support and sight lines are recomputed.  Nothing is written to disk.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict

from ._core import core

_CACHE: "OrderedDict[tuple, object]" = OrderedDict()
_CACHE_SIZE = 2
_LOCK = threading.Lock()
stats = {"hits": 0, "misses": 0}


def clear_cache() -> None:
    with _LOCK:
        _CACHE.clear()


def cache_key(cell) -> tuple:
    candidates, _ = core("planner").candidate_positions(cell)
    return core("cache").geometry_key(cell, candidates, 0.0), cell.planner.visibility


def prepared_for(cell, progress=None):
    """A Prepared for ``cell``, from the session cache when the geometry is unchanged."""
    planner = core("planner")
    need = core("importance").support_radius(cell.importance)
    key = cache_key(cell)
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is not None and need <= hit.support.radius + 1e-12:
        stats["hits"] += 1
        prepared = dataclasses.replace(hit, cell=cell, timings=dict(hit.timings, cache="hit"))
        return prepared
    stats["misses"] += 1
    occupancy = hit.occupancy if hit is not None else None
    prepared = planner.prepare(cell, progress, occupancy=occupancy)
    prepared.timings["cache"] = "miss"
    with _LOCK:
        _CACHE[key] = prepared
        _CACHE.move_to_end(key)
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return prepared


def run_plan(cell, progress=None):
    """(Prepared, ImportanceMap, Plan) for ``cell`` with its planner settings."""
    import time

    planner = core("planner")
    budget, importance = core("budget"), core("importance")
    budget.check_dense(cell.grid, cell.steps, importance.support_radius(cell.importance), cell.planner.memory_limit_gb)
    t0 = time.perf_counter()
    prepared = prepared_for(cell, progress)
    imp = planner.importance_for(prepared)
    result = planner.plan(prepared, imp, progress=progress)
    result.timings["total"] = time.perf_counter() - t0
    return prepared, imp, result


def run_evaluate(cell, poses, names, progress=None):
    """(Prepared, Plan) coverage of given poses, as ``camplace evaluate`` computes it."""
    planner = core("planner")
    prepared = planner.prepare(cell, progress, trace_candidates=False)
    return prepared, planner.evaluate(prepared, list(poses), names=list(names), progress=progress)


class Job:
    """A computation in a worker thread with progress and cancellation.

    ``fn(progress)`` runs in the thread; ``progress(stage, done, total)`` raises
    ``core.errors.Cancelled`` once :meth:`cancel` was called.  After :attr:`done` the outcome is
    in :attr:`result` or :attr:`error` (an exception instance).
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

    def _progress(self, stage, done, total):
        if self._cancel.is_set():
            raise core("errors").Cancelled()
        self.stage = stage
        self.fraction = done / total if total else 1.0

    def _run(self):
        try:
            self.result = self.fn(self._progress)
        except BaseException as exc:   # reported on the main thread
            self.error = exc

    def cancel(self):
        self._cancel.set()

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def join(self, timeout=None):
        self._thread.join(timeout)
        return self
