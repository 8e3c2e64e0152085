"""Mobile-manipulator cell files (Stähr et al. 2014): a ``cell.toml`` with a ``[mobile]`` table.

Such a file has ``[workspace]`` (the robot-centred work cell WC), ``[mobile]`` (platform, arm
URDF and path), ``[human]`` (the stick figure and its path), ``[sensors]`` (mount links,
orientation sampling, the depth camera, search settings), ``[danger]`` (eq. 18's constants),
``[[static]]`` obstacles in the world (as in every cell file) and ``[planner]`` (``threads``,
``memory_limit_gb``). It is read with the strict reader every cell file shares
(:mod:`camplace.cell.tables`): unknown keys are errors and every refusal is one line naming the
key, the problem and the fix. The format is documented
in ``docs/cell_format.md`` (section "Mobile manipulators").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .. import budget
from ..cell.tables import MAX_COORDINATE, Table, is_real, read_static, read_toml, short
from ..errors import CellError
from ..geometry.grid import Grid
from .danger import DangerParams, check_danger
from .human import HumanSpec, check_human
from .mounts import MountSpec
from .robot import MobileSpec
from .search import METHODS as SEARCH_METHODS


def is_mobile_data(data) -> bool:
    """Whether a parsed TOML document is a mobile-manipulator cell (it has a ``[mobile]`` table)."""
    return isinstance(data, dict) and "mobile" in data


def is_mobile_cell(path) -> bool:
    """Whether the cell file at ``path`` is a mobile-manipulator cell; False when it cannot be
    read (the ordinary reader then reports why)."""
    try:
        return is_mobile_data(read_toml(Path(path)))
    except CellError:
        return False


@dataclass(frozen=True)
class SensorSettings:
    """The depth camera and the search: field of view (deg), resolution (px), range
    [d_min, d_max) m, ``max_sensors``, weights (``w_hs`` None: chosen by
    :func:`camplace.mobile.search.default_w_hs`), ``bundle_resolution`` (cube-map bins per face
    edge), the search limits and ``search`` (the method of
    :func:`camplace.mobile.search.plan_sensors`: "auto", or "hand" for the hand-written searches)."""

    mount: MountSpec
    hfov_deg: float = 30.0
    vfov_deg: float = 40.0
    width: int = 64
    height: int = 50
    d_min: float = 0.2
    d_max: float = 8.0
    max_sensors: int = 3
    w_fa: float = 1.0
    w_hs: float | None = None
    bundle_resolution: int = 128
    time_limit: float = 120.0
    search: str = "auto"


@dataclass(frozen=True)
class MobileCellSpec:
    """Everything a mobile cell file says, validated; nothing loaded."""

    name: str
    source: str
    grid: Grid
    floor: bool
    mobile: MobileSpec
    human: HumanSpec
    sensors: SensorSettings
    danger: DangerParams
    static: tuple
    threads: int
    memory_limit_gb: float

    @property
    def base_dir(self) -> Path:
        return Path(self.source).parent


def _mobile(t: Table) -> MobileSpec:
    urdf = t.string("urdf", required=True, nonempty=True)
    joints = t.strings("joints")
    waypoints = t.tables("waypoints")
    if not waypoints:
        raise CellError(f"{t.where}.waypoints: missing; give at least one [[mobile.waypoints]] with time, base and joints_deg")
    times, bases, qs, labels = [], [], [], []
    for w in waypoints:
        labels.append(w.string("label", ""))
        times.append(w.number("time", required=True, minimum=0.0))
        b = w.vector("base", required=True)
        bases.append((b[0], b[1], math.radians(b[2])))
        q = w.raw("joints_deg")
        if q is None:
            raise CellError(f"{w.where}.joints_deg: missing; give one value per arm joint (degrees)")
        if not isinstance(q, list) or not q or not all(is_real(v) for v in q) or any(abs(v) > 1e6 for v in q):
            raise CellError(f"{w.where}.joints_deg = {short(q)}: must be a non-empty list of finite numbers (degrees)")
        qs.append(tuple(math.radians(v) for v in q))
        w.done()
    if any(b <= a for a, b in zip(times, times[1:])):
        raise CellError(f"{t.where}.waypoints: times {times} must strictly increase")
    if len({len(q) for q in qs}) != 1:
        raise CellError(f"{t.where}.waypoints: joints_deg have different lengths {[len(q) for q in qs]}; give every "
                        f"waypoint one value per joint")
    size = t.vector("platform_size", (0.8, 0.6, 0.6), bound=100.0)
    if min(size) <= 0:
        raise CellError(f"{t.where}.platform_size = {list(size)}: every side must be > 0 m")
    spec = MobileSpec(
        urdf=urdf, platform_size=size, arm_position=t.vector("arm_position", (0.2, 0.0, size[2])),
        arm_rpy=tuple(math.radians(v) for v in t.vector("arm_rpy_deg", (0.0, 0.0, 0.0))), joints=joints,
        waypoint_times=tuple(times), base_waypoints=tuple(bases), joint_waypoints=tuple(qs), labels=tuple(labels),
        step=t.number("step", 1.0, positive=True),
        geometry=t.string("geometry", "collision", choices=("collision", "visual")))
    t.done()
    return spec


def _human(t: Table) -> HumanSpec:
    waypoints = t.tables("waypoints")
    if not waypoints:
        raise CellError(f"{t.where}.waypoints: missing; give at least one [[human.waypoints]] with time, position "
                        f"and heading_deg")
    times, states = [], []
    for w in waypoints:
        times.append(w.number("time", required=True, minimum=0.0))
        xy = w.vector("position", required=True, length=2)
        states.append((xy[0], xy[1], math.radians(w.number("heading_deg", 0.0))))
        w.done()
    if any(b <= a for a, b in zip(times, times[1:])):
        raise CellError(f"{t.where}.waypoints: times {times} must strictly increase")
    spec = HumanSpec(height=t.number("height", 1.75, positive=True),
                     shoulder_width=t.number("shoulder_width", 0.45, positive=True),
                     waypoint_times=tuple(times), waypoints=tuple(states), step=t.number("step", 1.0, positive=True))
    t.done()
    return check_human(spec, t.where)


def _sensors(t: Table) -> SensorSettings:
    links = t.strings("links")
    if not links:
        raise CellError(f"{t.where}.links: missing or empty; name the links sensors may be mounted on, "
                        f"e.g. links = [\"platform\"]")
    mount = MountSpec(links=links, sampling=t.string("sampling", "surface", choices=("surface", "vertices")),
                      spacing=t.number("spacing", 0.05, positive=True), offset=t.number("offset", 0.01, minimum=0.0),
                      orientations_per_dof=t.integer("orientations_per_dof", 10, minimum=1))
    cap = budget.MOBILE_MAX_ORIENTATIONS_PER_DOF
    if mount.orientations_per_dof > cap:
        raise CellError(f"{t.where}.orientations_per_dof = {mount.orientations_per_dof}: at most {cap} "
                        f"({cap}³ orientations per position already); the paper uses 10")
    s = SensorSettings(
        mount=mount, hfov_deg=t.number("hfov_deg", 30.0), vfov_deg=t.number("vfov_deg", 40.0),
        width=t.integer("width", 64, minimum=1), height=t.integer("height", 50, minimum=1),
        d_min=t.number("d_min", 0.2, minimum=0.0), d_max=t.number("d_max", 8.0, positive=True),
        max_sensors=t.integer("max_sensors", 3, minimum=1), w_fa=t.number("w_fa", 1.0, minimum=0.0),
        w_hs=t.number("w_hs", None, positive=True), bundle_resolution=t.integer("bundle_resolution", 128, minimum=4),
        time_limit=t.number("time_limit", 120.0, positive=True),
        search=t.string("search", "auto", choices=SEARCH_METHODS))
    for key in ("hfov_deg", "vfov_deg"):
        if not 0.0 < getattr(s, key) < 180.0:
            raise CellError(f"{t.where}.{key} = {getattr(s, key):g}: must be between 0 and 180 degrees (exclusive)")
    if s.d_min >= s.d_max:
        raise CellError(f"{t.where}: d_min = {s.d_min:g} must be below d_max = {s.d_max:g} (m)")
    if s.bundle_resolution > budget.MOBILE_MAX_BUNDLE:
        raise CellError(f"{t.where}.bundle_resolution = {s.bundle_resolution}: at most {budget.MOBILE_MAX_BUNDLE} "
                        f"(6·R² rays per position)")
    if s.max_sensors > budget.MOBILE_MAX_SENSORS:
        raise CellError(f"{t.where}.max_sensors = {s.max_sensors}: at most {budget.MOBILE_MAX_SENSORS} (the search "
                        f"grows as C(|P_valid|, n))")
    t.done()
    return s


def _danger(t: Table | None) -> DangerParams:
    if t is None:
        return DangerParams()
    d = DangerParams(k1=t.number("k1", 1.0, minimum=0.0), k2=t.number("k2", 1.0, minimum=0.0),
                     gamma=t.number("gamma", 1.0), resolution=t.number("resolution", 0.05, positive=True),
                     min_distance=t.number("min_distance", 0.0, minimum=0.0))
    t.done()
    return check_danger(d, t.where)


def parse_mobile_data(data: dict, path, overrides: dict | None = None) -> MobileCellSpec:
    """:func:`parse_mobile_cell` of an already-read TOML document."""
    path = Path(path).resolve()
    top = Table(data, "")
    name = top.string("name", path.parent.name)
    w = top.table("workspace", required=True)
    grid = Grid.from_bounds(w.vector("min", required=True), w.vector("max", required=True),
                            w.number("cell_size", required=True, positive=True))
    floor = w.raw("floor", True)
    if not isinstance(floor, bool):
        raise CellError(f"workspace.floor = {short(floor)}: must be true or false")
    w.done()
    if grid.size > budget.MOBILE_MAX_CELLS:
        raise CellError(f"workspace: {grid.size} cells; at most {budget.MOBILE_MAX_CELLS:,} (use a larger cell_size)")
    mobile = _mobile(top.table("mobile", required=True))
    human = _human(top.table("human", required=True))
    sensors = _sensors(top.table("sensors", required=True))
    danger = _danger(top.table("danger"))
    static = tuple(read_static(s) for s in top.tables("static"))
    pl = top.table("planner")
    threads, memory = 0, 8.0
    if pl is not None:
        threads = pl.integer("threads", 0, minimum=0)
        memory = pl.number("memory_limit_gb", 8.0, positive=True)
        pl.done()
    top.done()
    over = {k: v for k, v in (overrides or {}).items() if v is not None}
    unknown = sorted(set(over) - {"threads", "max_sensors"})
    if unknown:
        raise CellError(f"overrides {unknown} do not apply to a mobile-manipulator cell; allowed: threads, max_sensors")
    if "threads" in over:
        if over["threads"] < 0:
            raise CellError(f"--threads {over['threads']}: must be >= 0")
        threads = over["threads"]
    if "max_sensors" in over:
        if not 1 <= over["max_sensors"] <= budget.MOBILE_MAX_SENSORS:
            raise CellError(f"--max-cameras {over['max_sensors']}: must be between 1 and {budget.MOBILE_MAX_SENSORS} "
                            f"for a mobile cell")
        from dataclasses import replace
        sensors = replace(sensors, max_sensors=over["max_sensors"])
    if any(abs(v) > MAX_COORDINATE for v in mobile.arm_position):
        raise CellError("mobile.arm_position: not plausible; check the units")
    return MobileCellSpec(name=name, source=str(path), grid=grid, floor=floor, mobile=mobile, human=human,
                          sensors=sensors, danger=danger, static=static, threads=threads, memory_limit_gb=memory)


def parse_mobile_cell(path, overrides: dict | None = None) -> MobileCellSpec:
    """Read and validate a mobile-manipulator cell file (no URDF or mesh is loaded).

    ``overrides``: ``threads``, ``max_sensors`` (e.g. from the command line).
    """
    path = Path(path).resolve()
    return parse_mobile_data(read_toml(path), path, overrides)
