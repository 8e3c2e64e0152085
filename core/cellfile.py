"""Reading ``cell.toml`` files into a :class:`~core.workcell.Workcell`.

The format is documented key by key in ``docs/cell_format.md`` and in the commented sample
``sample_scenes/ur3_cell/cell.toml``. Unknown keys are errors: a typo must never be ignored.
Paths are relative to the cell file.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from .camera import camera_model
from .errors import CellError
from .grid import Grid
from .robot import RobotSpec, ToolSpec, cycle_times, read_mesh, robot_hazards
from .transforms import apply, pose_matrix
from .workcell import (VISIBILITY_METHODS, AccessPlane, ClassificationTerm, ImportanceParams, MountVolume, PlannerSettings,
                       TriMesh, Workcell, WorkerZone, validate_workcell)


class _Table:
    """A TOML table read key by key; :meth:`done` rejects whatever was not read."""

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise CellError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def _get(self, key, default, required):
        self.used.add(key)
        if key not in self.data:
            if required:
                raise CellError(f"{self.where}.{key}: missing; add it to the cell file")
            return default
        return self.data[key]

    def number(self, key, default=None, required=False, positive=False, minimum=None):
        value = self._get(key, default, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CellError(f"{self.where}.{key} = {value!r}: must be a number")
        if positive and value <= 0:
            raise CellError(f"{self.where}.{key} = {value}: must be > 0")
        if minimum is not None and value < minimum:
            raise CellError(f"{self.where}.{key} = {value}: must be >= {minimum}")
        return float(value)

    def integer(self, key, default=None, required=False, minimum=None):
        value = self._get(key, default, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise CellError(f"{self.where}.{key} = {value!r}: must be a whole number")
        if minimum is not None and value < minimum:
            raise CellError(f"{self.where}.{key} = {value}: must be >= {minimum}")
        return int(value)

    def string(self, key, default=None, required=False, choices=None):
        value = self._get(key, default, required)
        if value is None:
            return None
        if not isinstance(value, str):
            raise CellError(f"{self.where}.{key} = {value!r}: must be a string")
        if choices and value not in choices:
            raise CellError(f"{self.where}.{key} = {value!r}: use one of {list(choices)}")
        return value

    def vector(self, key, default=None, required=False, length=3):
        if key not in self.data:
            self._get(key, default, required)
            return default
        value = self._get(key, default, required)
        if (not isinstance(value, list) or len(value) != length
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            raise CellError(f"{self.where}.{key} = {value!r}: must be a list of {length} numbers")
        return tuple(float(v) for v in value)

    def strings(self, key, default=()):
        value = self._get(key, default, False)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise CellError(f"{self.where}.{key}: must be a list of strings")
        return tuple(value)

    def table(self, key, required=False):
        value = self._get(key, None, required)
        return None if value is None else _Table(value, f"{self.where}.{key}" if self.where else key)

    def tables(self, key):
        value = self._get(key, [], False)
        if not isinstance(value, list):
            raise CellError(f"{self.where}.{key}: must be an array of tables ([[{key}]])")
        prefix = f"{self.where}.{key}" if self.where else key
        return [_Table(v, f"{prefix}[{i}]") for i, v in enumerate(value)]

    def raw(self, key, default=None):
        return self._get(key, default, False)

    def done(self):
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = self.where or "top level"
            raise CellError(f"{where}: unknown key(s) {unknown}; check the spelling (allowed: {sorted(self.used)})")


def read_toml(path: Path) -> dict:
    """Parse a TOML file; CellError naming the file and line when it is missing or malformed."""
    if not path.is_file():
        raise CellError(f"{path}: no such cell file; give the path to a cell.toml")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise CellError(f"{path}: malformed TOML ({exc}); fix the syntax there") from None


def _box_mesh(name, lo, hi) -> TriMesh:
    import trimesh

    lo, hi = np.asarray(lo), np.asarray(hi)
    if np.any(hi <= lo):
        raise CellError(f"static {name!r}: max {hi.tolist()} must exceed min {lo.tolist()} on every axis")
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2)
    return TriMesh(name, np.asarray(box.vertices, float), np.asarray(box.faces, np.int64))


def _static(t: _Table, base: Path) -> TriMesh:
    name = t.string("name", required=True)
    shape = t.string("shape", "box", choices=("box", "mesh"))
    if shape == "box":
        mesh = _box_mesh(name, t.vector("min", required=True), t.vector("max", required=True))
    else:
        tm = read_mesh(t.string("file", required=True), base, f"{t.where}.file")
        tm.apply_scale(t.number("scale", 1.0, positive=True))
        matrix = pose_matrix(t.vector("position", (0.0, 0.0, 0.0)), np.radians(t.vector("rpy_deg", (0.0, 0.0, 0.0))))
        mesh = TriMesh(name, apply(matrix, np.asarray(tm.vertices, float)), np.asarray(tm.faces, np.int64))
    t.done()
    return mesh


def _robot(t: _Table) -> RobotSpec:
    waypoints = t.tables("waypoints")
    times, values, labels = [], [], []
    for w in waypoints:
        labels.append(w.string("label", ""))
        times.append(w.number("time", required=True, minimum=0.0))
        q = w.raw("joints_deg")
        if not isinstance(q, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q):
            raise CellError(f"{w.where}.joints_deg: must be a list of numbers (degrees)")
        values.append(tuple(math.radians(v) for v in q))
        w.done()
    tools = []
    for tt in t.tables("tools"):
        tools.append(ToolSpec(
            name=tt.string("name", required=True), link=tt.string("link", required=True),
            shape=tt.string("shape", required=True, choices=("box", "cylinder", "mesh")),
            size=tt.vector("size", ()), radius=tt.number("radius", 0.0),
            length=tt.number("length", 0.0), file=tt.string("file", ""), scale=tt.number("scale", 1.0, positive=True),
            position=tt.vector("position", (0.0, 0.0, 0.0)),
            rpy=tuple(math.radians(v) for v in tt.vector("rpy_deg", (0.0, 0.0, 0.0)))))
        tt.done()
    step = t.number("step", required=True, positive=True)
    period = t.number("period", None, positive=True)
    if period is None:
        period = times[-1] - times[0] if times else 0.0
    spec = RobotSpec(
        urdf=t.string("urdf", required=True),
        base_position=t.vector("base_position", (0.0, 0.0, 0.0)),
        base_rpy=tuple(math.radians(v) for v in t.vector("base_rpy_deg", (0.0, 0.0, 0.0))),
        joints=t.strings("joints"), waypoint_times=tuple(times), waypoints=tuple(values), labels=tuple(labels),
        period=period, step=step, geometry=t.string("geometry", "collision", choices=("collision", "visual")),
        tools=tuple(tools))
    t.done()
    return spec


def load_cell(path, overrides: dict | None = None, progress=None) -> Workcell:
    """Read and validate a cell file, load the robot and sample its cycle.

    ``overrides`` replaces planner settings (keys of :class:`PlannerSettings`), e.g. from the CLI.
    """
    path = Path(path).resolve()
    base = path.parent
    top = _Table(read_toml(path), "")
    name = top.string("name", path.parent.name)
    g = top.table("grid", required=True)
    grid = Grid.from_bounds(g.vector("min", required=True), g.vector("max", required=True), g.number("voxel_size", required=True))
    g.done()

    planner_t = top.table("planner")
    spacing_default = 0.05
    planner_kwargs = {}
    if planner_t is not None:
        spacing_default = planner_t.number("candidate_spacing", 0.05, positive=True)
        planner_kwargs = {
            "max_cameras": planner_t.integer("max_cameras", 3, minimum=1),
            "target_coverage": planner_t.number("target_coverage", 0.999),
            "visibility": planner_t.string("visibility", "embree", choices=VISIBILITY_METHODS),
            "memory_limit_gb": planner_t.number("memory_limit_gb", 8.0, positive=True),
            "threads": planner_t.integer("threads", 0, minimum=0),
        }
        planner_t.done()
    planner_kwargs["candidate_spacing"] = spacing_default
    planner_kwargs.update({k: v for k, v in (overrides or {}).items() if v is not None})
    planner = PlannerSettings(**planner_kwargs)

    cam_t = top.table("camera")
    if cam_t is not None:
        model_name = cam_t.string("model", "d435-depth")
        overrides_cam = {k: cam_t.data[k] for k in ("hfov_deg", "vfov_deg", "width", "height", "near", "far") if k in cam_t.data}
        cam_t.used.update(overrides_cam)
        camera = camera_model(model_name, **overrides_cam)
        cam_t.done()
    else:
        camera = camera_model("d435-depth")

    imp_t = top.table("importance")
    importance = ImportanceParams()
    if imp_t is not None:
        extra = []
        for f in imp_t.tables("functions"):
            params = f.raw("params", {})
            if not isinstance(params, dict):
                raise CellError(f"{f.where}.params: must be a table of parameters")
            extra.append(ClassificationTerm(f.string("name", required=True), f.number("weight", 1.0), tuple(sorted(params.items()))))
            f.done()
        importance = ImportanceParams(imp_t.number("l_d", 0.2, positive=True), imp_t.number("l_v", 0.4, positive=True),
                                      imp_t.number("w_d", 1.0, minimum=0.0), imp_t.number("w_v", 1.0, minimum=0.0), tuple(extra))
        imp_t.done()

    mounts = []
    for m in top.tables("mount_volumes"):
        mounts.append(MountVolume(m.string("name", required=True), m.vector("min", required=True), m.vector("max", required=True),
                                  m.number("spacing", spacing_default, positive=True)))
        m.done()
    planes = []
    for a in top.tables("access_planes"):
        planes.append(AccessPlane(a.string("name", required=True), a.vector("point", required=True),
                                  a.vector("normal", required=True), a.number("l_max", required=True, positive=True)))
        a.done()
    zones = []
    for z in top.tables("worker_zones"):
        point = z.vector("point", None)
        lo = z.vector("min", point) if point is None else point
        hi = z.vector("max", point) if point is None else point
        if lo is None or hi is None:
            raise CellError(f"{z.where}: give either point = [x, y, z] or min and max")
        zones.append(WorkerZone(z.string("name", required=True), lo, hi, z.number("l_max", required=True, positive=True)))
        z.done()
    static = [_static(s, base) for s in top.tables("static")]
    robot_t = top.table("robot", required=True)
    robot_spec = _robot(robot_t)
    top.done()

    times = cycle_times(robot_spec)
    hazards = robot_hazards(robot_spec, times, base)
    cell = Workcell(name=name, grid=grid, times=times, period=robot_spec.period, hazards=hazards, static=tuple(static),
                    mount_volumes=tuple(mounts), access_planes=tuple(planes), worker_zones=tuple(zones), camera=camera,
                    importance=importance, planner=planner, source=str(path))
    return validate_workcell(cell)
