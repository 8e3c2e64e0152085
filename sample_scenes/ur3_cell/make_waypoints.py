"""Derive the UR3 sample cell's work-cycle waypoints by inverse kinematics.

The cell is the experiment of Oščádal et al. 2023, sec. 5 (Figs. 10-12): a UR3
with a screwdriver picks a screw from feeder C and screws it in at assembly
station A, then again from C to station B; the cycle C-A-C-B repeats.  Every
station is visited as approach pose (tool tip 0.10 m above the station's
working point) -> working pose (dwell) -> retreat (the approach pose again),
always with the tool pointing straight down (tool z = world -Z).

Running this script

* solves each station's two poses by damped-least-squares IK on the tool-tip
  position and the tool axis, seeded from one elbow-up configuration and
  continued from pose to pose, so successive waypoints are close in joint space;
* checks every waypoint (tip error < 1 mm, axis error < 1 deg, URDF limits,
  elbow-up, no joint step over 180 deg between waypoints, peak joint speed);
* samples the cycle (joint-linear, smoothstep per segment), takes the swept
  volume of the collision meshes and the tool, and checks that the [grid] of
  both cell files follows ``grid_bounds`` (that volume + 0.4 m, rounded out to
  0.05 m, clipped at the table top), and that the tool clears the boxes and the mount volumes;
* rewrites only the block between ``# BEGIN WAYPOINTS`` and ``# END WAYPOINTS``
  in ``cell.toml`` and ``cell_coarse.toml``.

``--check`` does all checks without writing; ``--markdown`` prints the README
tables.  ``check_waypoints(cell_path)`` is the test-suite entry point.

Frames and units: world Z up, metres, seconds; angles in the TOML in degrees.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from camplace.cell.robot import link_meshes, resolve_uri
from camplace.cell.robot import load_urdf as camplace_load_urdf
from camplace.geometry.transforms import rpy_matrix

CELL_DIR = Path(__file__).resolve().parent
CELL_FILES = (CELL_DIR / "cell.toml", CELL_DIR / "cell_coarse.toml")

PACKAGE_PREFIX = "package://example-robot-data/"
URDF_URI = PACKAGE_PREFIX + "robots/ur_description/urdf/ur3_robot.urdf"
JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
FLANGE = "tool0"

# --- layout (world frame: origin on the floor under the table centre, +Y away
# from the operator, Z up; the operator stands at the front edge y = -0.4) ---
TABLE_MIN = (-0.60, -0.40, 0.00)  # modelled as a solid block down to the floor
TABLE_MAX = (0.60, 0.40, 0.75)
TABLE_TOP = TABLE_MAX[2]
BASE_POSITION = (0.0, 0.10, TABLE_TOP)
# yaw -90 deg: with shoulder_pan = 0 the arm reaches towards the operator (-Y)
BASE_RPY_DEG = (0.0, 0.0, -90.0)

TOOL_RADIUS = 0.025
TOOL_LENGTH = 0.15  # tip = tool0 origin + TOOL_LENGTH * tool0 z

# name -> (box min, box max); the working point is the centre of the box top
STATIONS = {
    "A": ((-0.31, -0.21, TABLE_TOP), (-0.19, -0.09, 0.80)),  # assembly fixture, operator's left
    "B": ((0.19, -0.21, TABLE_TOP), (0.31, -0.09, 0.80)),  # assembly fixture, operator's right
    "C": ((0.30, 0.03, TABLE_TOP), (0.40, 0.17, 0.87)),  # screw feeder, right of the robot
}
STATIC_NAMES = {"A": "station_A", "B": "station_B", "C": "feeder_C"}
APPROACH_HEIGHT = 0.10
TOOL_DOWN = np.array([0.0, 0.0, -1.0])

# The cycle: (label, station, pose, duration of the segment that ENDS here).
# pose "above" = working point + APPROACH_HEIGHT, "work" = working point.
# Two waypoints with the same pose in a row are a dwell.  The first entry's
# duration is the wrap-around segment from the last waypoint (B_retreat).
APPROACH_TIME = 0.6  # s for the 0.10 m vertical approach or retreat (peak tip speed 0.25 m/s)
# Transfers are timed for a peak shoulder-pan speed of ~100 deg/s (UR3 limit 180):
# C <-> A turns the pan by ~135 deg, C <-> B by ~45 deg.
TRANSFER_CA = 2.0  # s
TRANSFER_CB = 1.1  # s
CYCLE = (
    ("C_above", "C", "above", TRANSFER_CB),  # wrap-around segment B_retreat -> C_above
    ("C_pick", "C", "work", APPROACH_TIME),
    ("C_pick_end", "C", "work", 0.5),  # picking the screw
    ("C_retreat", "C", "above", APPROACH_TIME),
    ("A_above", "A", "above", TRANSFER_CA),
    ("A_screw", "A", "work", APPROACH_TIME),
    ("A_screw_end", "A", "work", 1.0),  # screwing
    ("A_retreat", "A", "above", APPROACH_TIME),
    ("C_above_2", "C", "above", TRANSFER_CA),
    ("C_pick_2", "C", "work", APPROACH_TIME),
    ("C_pick_2_end", "C", "work", 0.5),
    ("C_retreat_2", "C", "above", APPROACH_TIME),
    ("B_above", "B", "above", TRANSFER_CB),
    ("B_screw", "B", "work", APPROACH_TIME),
    ("B_screw_end", "B", "work", 1.0),
    ("B_retreat", "B", "above", APPROACH_TIME),
)
PERIOD = round(sum(d for *_, d in CYCLE), 6)  # 14.0 s
LABELS = {label: (station, pose) for label, station, pose, _ in CYCLE}

# Elbow-up seed (robot frame): upper arm up, forearm forward, tool down.
SEED_DEG = (0.0, -90.0, 90.0, -90.0, -90.0, 0.0)

# Grid rule (see module docstring): margin = reach of the importance (l_v).
GRID_MARGIN = 0.4
GRID_ROUND = 0.05  # m, the fine voxel size
COARSE_VOXEL = 0.10  # m, cell_coarse.toml

POS_TOL = 1e-3  # m
AXIS_TOL_DEG = 1.0

BEGIN_MARK = "# BEGIN WAYPOINTS (generated by make_waypoints.py)"
END_MARK = "# END WAYPOINTS"


# ----------------------------------------------------------------- robot model
def package_root(package: str = "example-robot-data") -> Path:
    """Directory that ``package://<package>/`` stands for (cmeel's share dir)."""
    for entry in map(Path, sys.path):
        candidate = entry / "cmeel.prefix" / "share" / package
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"{package} not found under any cmeel.prefix on sys.path")


def urdf_path(uri: str = URDF_URI) -> Path:
    """The UR3's URDF file, resolved as CamPlace resolves a cell's ``robot.urdf``."""
    return resolve_uri(uri, CELL_DIR)


def load_urdf(uri: str = URDF_URI):
    """The UR3 as a yourdfpy.URDF, parsed as CamPlace parses it (no meshes)."""
    return camplace_load_urdf(urdf_path(uri))


def base_transform(position=BASE_POSITION, rpy_deg=BASE_RPY_DEG) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*np.radians(rpy_deg))
    T[:3, 3] = position
    return T


def axis_rotation(axis, angle) -> np.ndarray:
    """4x4 rotation about a unit axis (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return T


class Chain:
    """Serial chain root -> FLANGE read from the URDF, for fast FK and Jacobians.

    Only used inside the IK loop; every reported check goes through yourdfpy's
    own FK (``yourdfpy_tip``), and ``__init__`` cross-checks the two.
    """

    def __init__(self, urdf, joint_names=JOINTS, flange=FLANGE):
        by_child = {j.child: j for j in urdf.robot.joints}
        chain, link = [], flange
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].parent
        self.joints = chain[::-1]
        self.index = {name: i for i, name in enumerate(joint_names)}
        self.limits = np.array(
            [[urdf.joint_map[n].limit.lower, urdf.joint_map[n].limit.upper] for n in joint_names]
        )
        assert [j.name for j in self.joints if j.type == "revolute"] == list(joint_names)

    def fk(self, q, T_base):
        """World transform of FLANGE and, per actuated joint, (origin, axis) in world."""
        T = T_base.copy()
        axes = []
        for j in self.joints:
            T = T @ (j.origin if j.origin is not None else np.eye(4))
            if j.type == "revolute":
                angle = q[self.index[j.name]]
                axes.append((T[:3, 3].copy(), T[:3, :3] @ np.asarray(j.axis, float)))
                T = T @ axis_rotation(j.axis, angle)
        return T, axes


def tip_and_axis(T_flange, tool_length=TOOL_LENGTH):
    z = T_flange[:3, 2]
    return T_flange[:3, 3] + tool_length * z, z


def axis_error_deg(axis, target=TOOL_DOWN) -> float:
    c = np.clip(np.dot(axis, target) / np.linalg.norm(axis), -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def solve_ik(chain, T_base, target_tip, seed, target_axis=TOOL_DOWN, iters=300, tool_length=TOOL_LENGTH, limits=None):
    """Damped least squares on [tip position; tool axis].

    The orientation error is a x a* (no component about the tool axis), so the
    spin about the axis is left where the seed had it: the 6x6 solve asks for
    zero spin velocity, which is what keeps successive waypoints close.
    ``tool_length`` is the tip offset along the flange z axis; with ``limits`` ((J, 2) rad) each
    iterate is clipped into the joint limits (redundant arms such as the Panda need it).
    Shared with other sample cells (``sample_scenes/panda_cell/panda_waypoints.py``).
    Returns (q, tip error m, axis error deg).
    """
    q = np.array(seed, float)
    lam = 0.02
    for _ in range(iters):
        T, axes = chain.fk(q, T_base)
        tip, a = tip_and_axis(T, tool_length)
        e_p = target_tip - tip
        e_o = np.cross(a, target_axis)
        if np.linalg.norm(e_p) < 1e-9 and np.linalg.norm(e_o) < 1e-9 and np.dot(a, target_axis) > 0:
            break
        if np.dot(a, target_axis) < 0:  # pointing away: cross product vanishes, push anyway
            e_o = e_o + np.cross(a, np.cross(target_axis, a) + 1e-3 * np.array([1.0, 0, 0]))
        J = np.zeros((6, len(q)))
        for i, (o, z) in enumerate(axes):
            J[:3, i] = np.cross(z, tip - o)
            J[3:, i] = z
        e = np.concatenate([e_p, e_o])
        dq = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), e)
        step = np.max(np.abs(dq))
        if step > 0.2:  # keep each iteration local so the solution stays on the seed's branch
            dq *= 0.2 / step
        q = q + dq
        if limits is not None:
            q = np.clip(q, limits[:, 0], limits[:, 1])
    T, _ = chain.fk(q, T_base)
    tip, a = tip_and_axis(T, tool_length)
    return q, float(np.linalg.norm(tip - target_tip)), axis_error_deg(a, target_axis)


# ------------------------------------------------------------------- stations
def work_point(station: str) -> np.ndarray:
    lo, hi = (np.array(v, float) for v in STATIONS[station])
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2]])


def tip_target(label: str) -> np.ndarray:
    station, pose = LABELS[label]
    p = work_point(station)
    if pose == "above":
        p = p + np.array([0.0, 0.0, APPROACH_HEIGHT])
    return p


def pan_seed(T_base, target) -> float:
    """Shoulder-pan angle that points the arm plane at a target (robot frame).

    The UR3's tool flange sits ~0.112 m sideways of the arm plane (shoulder and
    wrist offsets), so the arm points a little past the target.
    """
    local = np.linalg.inv(T_base) @ np.append(target, 1.0)
    r = math.hypot(local[0], local[1])
    return math.atan2(local[1], local[0]) - math.asin(min(0.112 / r, 1.0))


def solve_cycle(chain, T_base):
    """Joint vectors per label, plus per-station IK results.

    Each station's approach pose is solved once, seeded from the feeder's
    solution with only the pan turned; its working pose is continued from the
    approach pose.  Repeated labels (C_above_2, retreats, dwell ends) reuse the
    same joints, so the cycle is exactly periodic.
    """
    solved = {}
    seed = np.radians(SEED_DEG)
    base_C = None
    for station in ("C", "A", "B"):
        above = work_point(station) + [0, 0, APPROACH_HEIGHT]
        s = (seed if base_C is None else base_C).copy()
        s[0] = pan_seed(T_base, above)
        q_above, *_ = solve_ik(chain, T_base, above, s)
        q_work, *_ = solve_ik(chain, T_base, work_point(station), q_above)
        if base_C is None:
            base_C = q_above
        solved[(station, "above")] = q_above
        solved[(station, "work")] = q_work
    return {label: solved[LABELS[label]] for label, *_ in CYCLE}


def cycle_times():
    """Waypoint times: the first waypoint at 0, the first duration closes the loop."""
    times, t = [], 0.0
    for i, (*_, d) in enumerate(CYCLE):
        if i > 0:
            t += d
        times.append(round(t, 6))
    return times


def sample_cycle(times, qs, period, dt):
    """Joint-linear interpolation with smoothstep per segment, wrapping at period."""
    times = np.asarray(times, float)
    qs = np.asarray(qs, float)
    ts = np.arange(0.0, period - 1e-9, dt)
    t_ext = np.append(times, period)
    q_ext = np.vstack([qs, qs[:1]])
    out = np.empty((len(ts), qs.shape[1]))
    for k, t in enumerate(ts):
        i = np.searchsorted(t_ext, t, side="right") - 1
        i = min(i, len(times) - 1)
        u = (t - t_ext[i]) / (t_ext[i + 1] - t_ext[i])
        s = u * u * (3 - 2 * u)
        out[k] = q_ext[i] + (q_ext[i + 1] - q_ext[i]) * s
    return ts, out


# -------------------------------------------------------------- yourdfpy check
def yourdfpy_tip(urdf, joint_names, q_rad, T_base, tool_length=TOOL_LENGTH, flange=FLANGE):
    """Tool tip and axis in world through yourdfpy's own FK (independent of ``Chain``); actuated
    joints not in ``joint_names`` (a gripper's fingers) stay at 0. The other sample robots'
    scripts call it with their own flange and tool length."""
    cfg = dict(zip(joint_names, q_rad))
    urdf.update_cfg([cfg.get(n, 0.0) for n in urdf.actuated_joint_names])
    T = T_base @ urdf.get_transform(flange, urdf.base_link)
    return tip_and_axis(T, tool_length)


def swept_hazards(cell_path: Path, step: float = 0.05):
    """CamPlace's own hazard bodies of ``cell_path`` re-sampled every ``step`` s (for the
    swept-volume checks of the waypoint scripts)."""
    from camplace.cell.cellfile import load_cell

    text = re.sub(r"(?m)^step = [0-9.]+", f"step = {step}", cell_path.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "swept.toml"
        path.write_text(text)
        return load_cell(path).hazards


def read_cell(cell_path):
    with open(cell_path, "rb") as f:
        return tomllib.load(f)


def _tool_tip_length(cell) -> float:
    """Tip offset along tool0 z from the cell's screwdriver (cylinder, axis = local z)."""
    for tool in cell["robot"].get("tools", []):
        if tool["name"] == "screwdriver":
            assert tool["link"] == FLANGE and tool["shape"] == "cylinder"
            assert tuple(tool.get("rpy_deg", (0, 0, 0))) == (0, 0, 0)
            return float(tool["position"][2] + tool["length"] / 2)
    raise KeyError("no screwdriver tool in the cell")


def check_waypoints(cell_path):
    """FK-check a cell file's waypoints against the station targets in this script.

    Re-reads ``[[robot.waypoints]]`` from ``cell_path`` (placement, joint order and
    the screwdriver's tip offset from the same file), runs yourdfpy's FK and
    returns ``[(label, tip position error in m, tool-axis error in deg), ...]``
    in file order.  Targets come from ``tip_target(label)``; the axis target is
    world -Z.  Raises KeyError for a label this script does not know.
    """
    cell = read_cell(cell_path)
    robot = cell["robot"]
    if robot["urdf"] != URDF_URI:
        raise ValueError(f"{cell_path}: unexpected robot {robot['urdf']}")
    urdf = load_urdf()
    T_base = base_transform(robot["base_position"], robot["base_rpy_deg"])
    tool_length = _tool_tip_length(cell)
    out = []
    for wp in robot["waypoints"]:
        tip, axis = yourdfpy_tip(urdf, robot["joints"], np.radians(wp["joints_deg"]), T_base, tool_length)
        out.append(
            (wp["label"], float(np.linalg.norm(tip - tip_target(wp["label"]))), axis_error_deg(axis))
        )
    return out


# --------------------------------------------------------------- swept volume
def link_point_sets(urdf):
    """Per link with collision geometry: (link name, convex-hull vertices in the link frame)."""
    import trimesh

    meshes = link_meshes(urdf, urdf_path(), "collision")
    return [(link, np.asarray(trimesh.Trimesh(v, f, process=False).convex_hull.vertices)) for link, (v, f) in meshes.items()]


def tool_points(n=24):
    """Screwdriver cylinder surface points in the tool0 frame."""
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([TOOL_RADIUS * np.cos(phi), TOOL_RADIUS * np.sin(phi)], axis=1)
    pts = [np.column_stack([ring, np.full(n, z)]) for z in np.linspace(0.0, TOOL_LENGTH, 7)]
    return np.vstack(pts)


def swept_points(urdf, T_base, qs):
    """World points of collision hulls (robot) and tool for every sampled q.

    Returns (robot_points [S, N, 3], tool_points [S, M, 3]).
    """
    sets = link_point_sets(urdf)
    tp = np.column_stack([tool_points(), np.ones(len(tool_points()))])
    robot_pts, tool_pts = [], []
    for q in qs:
        urdf.update_cfg(dict(zip(JOINTS, q)))
        pts = []
        for link, v in sets:
            T = T_base @ urdf.get_transform(link, urdf.base_link)
            pts.append(v @ T[:3, :3].T + T[:3, 3])
        robot_pts.append(np.vstack(pts))
        Tf = T_base @ urdf.get_transform(FLANGE, urdf.base_link)
        tool_pts.append((tp @ Tf.T)[:, :3])
    return np.array(robot_pts), np.array(tool_pts)


def box_distance(points, lo, hi):
    """Euclidean distance from points to an axis-aligned box (0 inside)."""
    d = np.maximum(np.maximum(np.asarray(lo) - points, points - np.asarray(hi)), 0.0)
    return np.linalg.norm(d, axis=-1)


def grid_bounds(points):
    """The cell's [grid] rule.

    Swept bounds + GRID_MARGIN, rounded out to 0.05 m, z clipped at the table
    top (no worker below it); then each max is pushed out by 0.05 m where
    needed so every extent is a whole number of 0.10 m voxels too, which lets
    cell.toml (0.05 m) and cell_coarse.toml (0.10 m) share the same bounds.
    """
    lo = points.reshape(-1, 3).min(0) - GRID_MARGIN
    hi = points.reshape(-1, 3).max(0) + GRID_MARGIN
    lo = np.floor(lo / GRID_ROUND + 1e-9) * GRID_ROUND
    hi = np.ceil(hi / GRID_ROUND - 1e-9) * GRID_ROUND
    lo[2] = max(lo[2], TABLE_TOP)
    odd = np.abs(np.round((hi - lo) / COARSE_VOXEL) * COARSE_VOXEL - (hi - lo)) > 1e-6
    hi = hi + odd * GRID_ROUND
    return np.round(lo, 3), np.round(hi, 3)


def candidate_count(lo, hi, spacing):
    """Positions per mount volume: floor(extent / spacing) + 1 per axis (with a float guard)."""
    n = np.floor((np.asarray(hi) - np.asarray(lo)) / spacing + 1e-6).astype(int) + 1
    return int(np.prod(n)), tuple(int(v) for v in n)


# ------------------------------------------------------------------ TOML block
def waypoint_block(times, qs) -> str:
    lines = [BEGIN_MARK]
    lines.append("# Tool tip targets (world, m) live in make_waypoints.py; tool z = world -Z at all of them.")
    for (label, station, pose, _), t, q in zip(CYCLE, times, qs):
        tip = tip_target(label)
        what = "0.10 m above" if pose == "above" else "at"
        lines.append("[[robot.waypoints]]")
        lines.append(
            f'{f"label = {chr(34)}{label}{chr(34)}":<24}# tip {what} {STATIC_NAMES[station]}\'s '
            f"working point, ({tip[0]:.3f}, {tip[1]:.3f}, {tip[2]:.3f})"
        )
        lines.append(f"{f'time = {t:.2f}':<24}# s from the start of the cycle")
        vals = ", ".join(f"{v:9.4f}" for v in np.degrees(q))
        lines.append(f"joints_deg = [{vals}]  # in the order of robot.joints")
    lines.append(END_MARK)
    return "\n".join(lines)


def write_block(path: Path, block: str, begin: str = BEGIN_MARK, end: str = END_MARK) -> None:
    """Replace the generated block between ``begin`` and ``end`` in a cell file."""
    text = path.read_text()
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise ValueError(f"{path}: waypoint markers not found")
    path.write_text(pattern.sub(lambda _: block, text, count=1))


# ----------------------------------------------------------------------- main
def analyse():
    """Solve the cycle and compute every check; returns a dict of results."""
    urdf = load_urdf()
    chain = Chain(urdf)
    T_base = base_transform()
    qmap = solve_cycle(chain, T_base)
    labels = [label for label, *_ in CYCLE]
    # Round as the TOML will hold them, so every check sees the written values.
    qs = np.radians(np.round(np.degrees([qmap[l] for l in labels]), 4))
    times = cycle_times()

    rows = []
    for label, q in zip(labels, qs):
        tip, axis = yourdfpy_tip(urdf, JOINTS, q, T_base)
        T, _ = chain.fk(q, T_base)
        assert np.allclose(T[:3, 3] + TOOL_LENGTH * T[:3, 2], tip, atol=1e-9), "chain FK != yourdfpy FK"
        rows.append((label, tip_target(label), tip, float(np.linalg.norm(tip - tip_target(label))),
                     axis_error_deg(axis), axis))

    # elbow-up: the elbow (forearm_link origin) above the shoulder-wrist line
    elbow_up = []
    for q in qs:
        urdf.update_cfg(dict(zip(JOINTS, q)))
        s, e, w = (urdf.get_transform(l, urdf.base_link)[:3, 3]
                   for l in ("upper_arm_link", "forearm_link", "wrist_1_link"))
        u = (e - s) - np.dot(e - s, w - s) / np.dot(w - s, w - s) * (w - s)
        elbow_up.append(u[2] > 0)

    steps = np.degrees(np.abs(np.diff(np.vstack([qs, qs[:1]]), axis=0)))
    durations = np.diff(np.append(times, PERIOD))
    peak_speed = 1.5 * steps / durations[:, None]  # smoothstep peak = 1.5 x mean

    ts, qsamp = sample_cycle(times, qs, PERIOD, 0.02)
    robot_pts, tool_pts = swept_points(urdf, T_base, qsamp)
    all_pts = np.concatenate([robot_pts, tool_pts], axis=1)
    tip_path = np.array([yourdfpy_tip(urdf, JOINTS, q, T_base)[0] for q in qsamp])
    tip_speed = np.linalg.norm(np.diff(np.vstack([tip_path, tip_path[:1]]), axis=0), axis=1) / 0.02

    return dict(urdf=urdf, chain=chain, T_base=T_base, labels=labels, qs=qs, times=times,
                rows=rows, elbow_up=elbow_up, steps=steps, peak_speed=peak_speed,
                ts=ts, qsamp=qsamp, robot_pts=robot_pts, tool_pts=tool_pts, all_pts=all_pts,
                tip_path=tip_path, tip_speed=tip_speed, grid=grid_bounds(all_pts))


def segment_contacts(ts, times):
    """Per sampled time, the stations whose working pose ends or starts its segment.

    Only those stations' boxes may touch the tool tip at that time.
    """
    t_ext = np.append(times, PERIOD)
    out = []
    for t in ts:
        i = min(np.searchsorted(t_ext, t, side="right") - 1, len(times) - 1)
        ends = (CYCLE[i], CYCLE[(i + 1) % len(CYCLE)])
        out.append({STATIC_NAMES[st] for _, st, pose, _ in ends if pose == "work"})
    return out


def clearance_report(res, cell):
    """Min distances (m) of the moving robot and the tool to static boxes and mount volumes.

    Robot links exclude base_link and shoulder_link (they stand on the table by
    design).  For the tool, samples on segments into, at or out of a station's
    working pose are left out for that station's box, where the tip touches the
    part on purpose.
    """
    urdf = res["urdf"]
    sets = link_point_sets(urdf)
    moving = np.concatenate([np.full(len(v), not any(k in node for k in ("base", "shoulder")))
                             for node, v in sets])
    rob = res["robot_pts"][:, moving]
    tool = res["tool_pts"]
    contacts = segment_contacts(res["ts"], res["times"])
    out = []
    for st in cell["static"]:
        lo, hi = st["min"], st["max"]
        out.append((st["name"], "robot links", float(box_distance(rob, lo, hi).min())))
        free = np.array([st["name"] not in c for c in contacts])
        out.append((st["name"], "tool, no contact", float(box_distance(tool[free], lo, hi).min())))
    for mv in cell["mount_volumes"]:
        out.append((mv["name"], "robot + tool", float(box_distance(res["all_pts"], mv["min"], mv["max"]).min())))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="check only, write nothing")
    ap.add_argument("--markdown", action="store_true", help="print the README tables")
    args = ap.parse_args(argv)

    res = analyse()
    ok = True

    print(f"UR3 cell: base {BASE_POSITION} rpy_deg {BASE_RPY_DEG}, period {PERIOD:.2f} s\n")
    print("Station working points (tool tip, world m):")
    for s in STATIONS:
        print(f"  {s} ({STATIC_NAMES[s]}): {np.round(work_point(s), 3).tolist()}")
    print()
    hdr = f"{'label':<14}{'t/s':>6}  {'target tip (m)':<24}{'pos err (mm)':>13}{'axis err (deg)':>15}  {'elbow':<6} joints_deg"
    print(hdr)
    print("-" * len(hdr))
    for (label, target, tip, pe, ae, _), t, q, up in zip(res["rows"], res["times"], res["qs"], res["elbow_up"]):
        print(f"{label:<14}{t:6.2f}  {str(np.round(target, 3).tolist()):<24}{pe * 1e3:13.2e}{ae:15.2e}  "
              f"{'up' if up else 'DOWN':<6} {np.round(np.degrees(q), 2).tolist()}")
        ok &= pe < POS_TOL and ae < AXIS_TOL_DEG and up
    lim = res["chain"].limits
    within = np.all((res["qs"] >= lim[:, 0]) & (res["qs"] <= lim[:, 1]))
    print(f"\nall joints within URDF limits: {within}")
    ok &= bool(within)
    max_step = res["steps"].max()
    print(f"largest joint change between successive waypoints (incl. wrap): {max_step:.1f} deg "
          f"({JOINTS[int(np.argmax(res['steps'].max(0)))]})")
    ok &= max_step < 180.0
    print(f"peak joint speed (smoothstep = 1.5 x mean): {res['peak_speed'].max():.0f} deg/s "
          f"(UR3 limits 180 deg/s base/shoulder/elbow, 360 deg/s wrists)")
    print(f"peak tool-tip speed: {res['tip_speed'].max():.2f} m/s")

    lo, hi = res["grid"]
    sw = res["all_pts"].reshape(-1, 3)
    print(f"\nswept volume (collision meshes + tool): min {np.round(sw.min(0), 3).tolist()} "
          f"max {np.round(sw.max(0), 3).tolist()}")
    print(f"grid rule gives min {lo.tolist()} max {hi.tolist()}")

    for path in CELL_FILES:
        cell = read_cell(path)
        g = cell["grid"]
        shape = np.round((np.array(g["max"]) - np.array(g["min"])) / g["voxel_size"]).astype(int)
        print(f"\n{path.name}: grid {g['min']} .. {g['max']} @ {g['voxel_size']} m -> shape {shape.tolist()}"
              f" ({int(np.prod(shape))} voxels), step {cell['robot']['step']} s -> "
              f"{cell['robot']['period'] / cell['robot']['step']:.1f} steps/cycle")
        if not (np.allclose(g["min"], lo) and np.allclose(g["max"], hi)):
            print(f"  MISMATCH: [grid] should be min = {lo.tolist()}, max = {hi.tolist()}")
            ok = False
        if abs(cell["robot"]["period"] - PERIOD) > 1e-9:
            print(f"  MISMATCH: period should be {PERIOD}")
            ok = False
        robot = cell["robot"]
        if (tuple(robot["base_position"]) != BASE_POSITION or tuple(robot["base_rpy_deg"]) != BASE_RPY_DEG
                or tuple(robot["joints"]) != JOINTS or abs(_tool_tip_length(cell) - TOOL_LENGTH) > 1e-12):
            print("  MISMATCH: robot placement / joints / tool differ from this script")
            ok = False
        statics = {s["name"]: s for s in cell["static"]}
        want = {STATIC_NAMES[k]: v for k, v in STATIONS.items()} | {"table": (TABLE_MIN, TABLE_MAX)}
        for name, (bmin, bmax) in want.items():
            if name not in statics or not (np.allclose(statics[name]["min"], bmin)
                                           and np.allclose(statics[name]["max"], bmax)):
                print(f"  MISMATCH: static {name} should be min = {list(bmin)}, max = {list(bmax)}")
                ok = False
        total = 0
        for mv in cell["mount_volumes"]:
            n, per_axis = candidate_count(mv["min"], mv["max"], mv["spacing"])
            total += n
            print(f"  mount volume {mv['name']:<6} {mv['min']} .. {mv['max']} @ {mv['spacing']} m: "
                  f"{per_axis} = {n} candidates")
        print(f"  total candidates: {total}")
        if path.name == "cell.toml" and total < 1000:
            print("  MISMATCH: fewer than 1000 candidate positions")
            ok = False

    cell = read_cell(CELL_FILES[0])
    print("\nclearances over the sampled cycle (m):")
    for name, what, d in clearance_report(res, cell):
        print(f"  {name:<10} {what:<20} {d:7.3f}")
        if what == "robot links" and name != "table" and d < 0.02:
            ok = False
        if what.startswith("tool") and d < 0.02:
            ok = False
        if what == "robot + tool" and d < 0.10:
            ok = False

    if args.markdown:
        print_markdown(res, cell)

    if not ok:
        print("\nCHECK FAILED")
        return 1
    if not args.check:
        block = waypoint_block(res["times"], res["qs"])
        for path in CELL_FILES:
            write_block(path, block)
            print(f"wrote waypoints into {path.name}")
        for path in CELL_FILES:
            for label, pe, ae in check_waypoints(path):
                assert pe < POS_TOL and ae < AXIS_TOL_DEG, (path, label, pe, ae)
        print("re-read check passed for both files")
    print("OK")
    return 0


def print_markdown(res, cell):
    print("\n| waypoint | t (s) | tool tip x, y, z (m) | tool axis | pos err (mm) | axis err (deg) |")
    print("|---|---:|---|---|---:|---:|")
    for (label, target, tip, pe, ae, axis), t in zip(res["rows"], res["times"]):
        axis = np.round(axis, 4) + 0.0  # no "-0.0000"
        print(f"| `{label}` | {t:.2f} | {tip[0]:.3f}, {tip[1]:.3f}, {tip[2]:.3f} | "
              f"{axis[0]:.4f}, {axis[1]:.4f}, {axis[2]:.4f} | {pe * 1e3:.1e} | {ae:.1e} |")
    print("\n| waypoint | " + " | ".join(JOINTS) + " |")
    print("|---|" + "---:|" * len(JOINTS))
    for label, q in zip(res["labels"], res["qs"]):
        print(f"| `{label}` | " + " | ".join(f"{v:.2f}" for v in np.degrees(q)) + " |")


if __name__ == "__main__":
    sys.exit(main())
