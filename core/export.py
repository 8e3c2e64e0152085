"""Result files — the contract with the Blender add-on, reports and other tools.

Formats are versioned and documented in ``docs/formats.md``:
``plan.json`` (``camplace.plan/1``), ``evaluation.json`` (``camplace.evaluation/1``, same
fields) and ``importance.npz``. :func:`write_outputs` stages everything in a temporary
folder and moves it into place only when every file is written, so a failure never leaves
half a result behind.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import tempfile
from pathlib import Path

import numpy as np

from . import __version__
from .camera import pose_from_quaternion, pose_from_vectors, look_at
from .errors import CellError

PLAN_FORMAT = "camplace.plan/1"
EVALUATION_FORMAT = "camplace.evaluation/1"


def versions() -> dict:
    """Versions of CamPlace and the libraries that shape the numbers."""
    out = {"camplace": __version__, "python": platform.python_version(), "numpy": np.__version__}
    for name in ("embreex", "trimesh", "yourdfpy"):
        try:
            from importlib.metadata import version

            out[name] = version(name)
        except Exception:
            out[name] = None
    return out


def _fraction(value) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else round(float(value), 9)


def plan_document(cell, plan, kind: str = "plan") -> dict:
    """The plan.json / evaluation.json dictionary for a :class:`core.planner.Plan`."""
    p = cell.planner
    imp = cell.importance
    return {
        "format": PLAN_FORMAT if kind == "plan" else EVALUATION_FORMAT,
        "cell": {"name": cell.name, "source": cell.source, "grid": {
            "origin": list(cell.grid.origin), "voxel_size": cell.grid.voxel_size, "shape": list(cell.grid.shape)},
            "period_s": cell.period},
        "settings": {
            "max_cameras": p.max_cameras, "target_coverage": p.target_coverage, "candidate_spacing": p.candidate_spacing,
            "importance": {"l_d": imp.l_d, "l_v": imp.l_v, "w_d": imp.w_d, "w_v": imp.w_v,
                           "functions": [{"name": t.name, "weight": t.weight, "params": dict(t.params)} for t in imp.extra]},
            "access_planes": [{"name": a.name, "point": list(a.point), "normal": list(a.normal), "l_max": a.l_max}
                              for a in cell.access_planes],
            "worker_zones": [{"name": z.name, "min": list(z.min), "max": list(z.max), "l_max": z.l_max} for z in cell.worker_zones],
            "mount_volumes": [{"name": m.name, "min": list(m.min), "max": list(m.max), "spacing": m.spacing}
                              for m in cell.mount_volumes],
        },
        "visibility": plan.visibility,
        "camera_model": cell.camera.as_dict(),
        "cameras": [dict({"name": c.name}, **c.pose.as_dict(), gain=_fraction(c.gain), coverage=_fraction(c.coverage))
                    for c in plan.cameras],
        "coverage": _fraction(plan.coverage),
        "coverage_per_step": [_fraction(v) for v in plan.coverage_per_step],
        "stop_reason": plan.stop_reason,
        "steps": cell.steps,
        "times_s": [round(float(t), 9) for t in cell.times],
        "timings_s": {k: (round(float(v), 4) if isinstance(v, (int, float)) else v) for k, v in plan.timings.items()},
        "versions": versions(),
    }


def importance_arrays(cell, occupancy, importance) -> dict:
    """Arrays of importance.npz (see docs/formats.md)."""
    return {
        "origin": np.asarray(cell.grid.origin, np.float64),
        "voxel_size": np.float64(cell.grid.voxel_size),
        "shape": np.asarray(cell.grid.shape, np.int64),
        "times": np.asarray(cell.times, np.float64),
        "importance": importance.importance.astype(np.float32),
        "occupied": occupancy.occupied.astype(bool),
        "static_occupied": occupancy.static_occupied.astype(bool),
        "velocity": occupancy.velocity.astype(np.float32),
        "access_weight": importance.access_weight.astype(np.float32),
    }


def write_outputs(out_dir, files: dict) -> list:
    """Write ``{name: dict (JSON) | dict of arrays (npz) | callable(path)}`` into ``out_dir`` atomically."""
    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    if out_dir.exists() and not out_dir.is_dir():
        raise CellError(f"--out {out_dir}: exists and is not a folder; choose another path")
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=parent))
    try:
        for name, content in files.items():
            target = staging / name
            if name.endswith(".json"):
                target.write_text(json.dumps(content, indent=2) + "\n")
            elif name.endswith(".npz"):
                with open(target, "wb") as fh:
                    np.savez_compressed(fh, **content)
            else:
                content(target)
        out_dir.mkdir(exist_ok=True)
        written = []
        for name in files:
            os.replace(staging / name, out_dir / name)
            written.append(out_dir / name)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def read_camera_file(path) -> tuple:
    """Poses and names from a plan.json / evaluation.json or a JSON list of poses.

    Each pose is ``{"position", "quaternion_wxyz"}``, ``{"position", "forward"[, "up"]}`` or
    ``{"position", "look_at"}`` (m, world); ``name`` is optional.
    """
    path = Path(path)
    if not path.is_file():
        raise CellError(f"--cameras {path}: no such file; give a plan.json or a JSON list of camera poses")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CellError(f"--cameras {path}: not valid JSON ({exc}); fix the file") from None
    if isinstance(data, dict):
        if "cameras" not in data:
            raise CellError(f"--cameras {path}: a JSON object needs a 'cameras' list (as in plan.json)")
        data = data["cameras"]
    if not isinstance(data, list) or not data:
        raise CellError(f"--cameras {path}: expected a non-empty list of camera poses")
    poses, names = [], []
    for i, entry in enumerate(data):
        where = f"--cameras {path}: camera {i + 1}"
        if not isinstance(entry, dict):
            raise CellError(f"{where}: expected an object with 'position' and an orientation")
        try:
            pos = _vec(entry.get("position"), where, "position")
            if "quaternion_wxyz" in entry:
                q = np.asarray(entry["quaternion_wxyz"], float)
                if q.shape != (4,) or np.linalg.norm(q) < 1e-9:
                    raise CellError(f"{where}: quaternion_wxyz must be 4 numbers, not all zero")
                pose = pose_from_quaternion(pos, q)
            elif "forward" in entry:
                up = entry.get("up")
                pose = pose_from_vectors(pos, _vec(entry["forward"], where, "forward"), None if up is None else _vec(up, where, "up"))
            elif "look_at" in entry:
                pose = look_at(pos, _vec(entry["look_at"], where, "look_at"))
            else:
                raise CellError(f"{where}: give 'quaternion_wxyz', 'forward' (and 'up') or 'look_at'")
        except (TypeError, ValueError) as exc:
            if isinstance(exc, CellError):
                raise
            raise CellError(f"{where}: malformed pose ({exc})") from None
        poses.append(pose)
        names.append(str(entry.get("name", f"Camera_{i + 1}")))
    return tuple(poses), tuple(names)


def _vec(value, where, key):
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise CellError(f"{where}: '{key}' must be a list of 3 numbers, got {value!r}")
    return np.asarray(value, float)
