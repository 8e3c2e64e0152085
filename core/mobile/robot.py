"""Mobile manipulators (Stähr et al. 2014, section 2): a box platform moving in the plane with
an arm from a URDF on top; a robot state per step along a path of waypoints.

The robot state is eq. 2's q_r = [x, y, θ, a_1 … a_J]: the platform pose in the world (x, y in
m, θ in rad about world Z) and the arm's joint values (rad). Everything CamPlace computes for
this robot lives in the robot frame T_mr (the paper's robot-centred work cell WC moves with
the platform): link poses are ``mr_T_link``, and the world (environment, human) is brought into
that frame by T_mr⁻¹.

Between waypoints the platform and the arm make smooth point-to-point moves (smoothstep: zero
velocity at every waypoint, as the paper's robot that stops before each turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CellError

#: Name of the platform's link (the box); the arm's links keep their URDF names.
PLATFORM = "platform"


@dataclass(frozen=True)
class MobileSpec:
    """A mobile manipulator and its path.

    ``platform_size`` (x, y, z) m: the box, centred on the robot frame's origin in x and y,
    standing on z = 0. ``arm_position`` (m) / ``arm_rpy`` (rad): the arm's base link in the robot
    frame. ``waypoint_times`` (W,) s, ``base_waypoints`` (W, 3) [x m, y m, θ rad] in the world,
    ``joint_waypoints`` (W, J) rad in the order of ``joints``; ``step`` (s) between states.
    """

    urdf: str
    platform_size: tuple = (0.8, 0.6, 0.6)
    arm_position: tuple = (0.2, 0.0, 0.6)
    arm_rpy: tuple = (0.0, 0.0, 0.0)
    joints: tuple = ()
    waypoint_times: tuple = (0.0,)
    base_waypoints: tuple = ((0.0, 0.0, 0.0),)
    joint_waypoints: tuple = ((),)
    labels: tuple = ()
    step: float = 1.0
    geometry: str = "collision"


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A loaded mobile manipulator: link meshes in their own frames and the arm's URDF.

    ``meshes`` {link: (vertices (V, 3), faces (F, 3))} including :data:`PLATFORM`;
    ``joints`` the arm's joint names in waypoint order.
    """

    spec: MobileSpec
    urdf: object
    meshes: dict
    joints: tuple

    @property
    def links(self) -> tuple:
        return tuple(sorted(self.meshes))


@dataclass(frozen=True)
class RobotStates:
    """Robot states along the path: ``times`` (T,) s, ``base`` (T, 3) [x, y, θ], ``joints`` (T, J) rad."""

    times: np.ndarray
    base: np.ndarray
    joints: np.ndarray

    def __len__(self) -> int:
        return len(self.times)


def platform_mesh(size) -> tuple:
    """Vertices (8, 3) and faces (12, 3) of the platform box (centred in x, y; z from 0 to size z)."""
    import trimesh

    box = trimesh.creation.box(extents=size)
    box.apply_translation((0.0, 0.0, size[2] / 2.0))
    return np.asarray(box.vertices, float), np.asarray(box.faces, np.int64)


def load_robot(spec: MobileSpec, cell_dir: Path) -> RobotModel:
    """The arm's URDF (via :mod:`camplace.cell.robot`) and the platform box, checked against the
    waypoints (joint counts and limits)."""
    from ..cell.robot import (
        RobotSpec,
        check_waypoints,
        link_meshes,
        load_urdf,
        resolve_uri,
    )

    if len(spec.platform_size) != 3 or min(spec.platform_size) <= 0:
        raise CellError(f"mobile.platform_size = {list(spec.platform_size)}: needs [x, y, z], each > 0 m")
    path = resolve_uri(spec.urdf, Path(cell_dir))
    urdf = load_urdf(path, "mobile.urdf")
    check = RobotSpec(urdf=spec.urdf, joints=spec.joints, waypoint_times=spec.waypoint_times,
                      waypoints=spec.joint_waypoints, labels=spec.labels)
    try:
        names = check_waypoints(urdf, check)
    except CellError as exc:
        # The shared check names the first method's keys; here they live under [mobile].
        raise CellError(str(exc).replace("robot.waypoints", "mobile.waypoints").replace("robot.joints", "mobile.joints")) from None
    meshes = link_meshes(urdf, path, spec.geometry)
    if PLATFORM in meshes:
        raise CellError(f"mobile.urdf: {path} has a link named {PLATFORM!r}, the name of the platform; rename that link")
    meshes[PLATFORM] = platform_mesh(spec.platform_size)
    return RobotModel(spec, urdf, meshes, tuple(names))


def _smoothstep_path(knots_t: np.ndarray, knots: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Values (T, D) at ``times``: smoothstep moves between consecutive knots, held at the ends."""
    if len(knots_t) == 1:
        return np.repeat(knots[:1], len(times), axis=0)
    t = np.clip(np.asarray(times, float), knots_t[0], knots_t[-1])
    seg = np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, len(knots_t) - 2)
    tau = (t - knots_t[seg]) / (knots_t[seg + 1] - knots_t[seg])
    s = tau * tau * (3.0 - 2.0 * tau)
    return knots[seg] + s[:, None] * (knots[seg + 1] - knots[seg])


def path_times(waypoint_times, step: float) -> np.ndarray:
    """State times (T,) s: from the first to the last waypoint every ``step`` s (the last
    waypoint is included when the span is a whole number of steps)."""
    tw = np.asarray(waypoint_times, float)
    if step <= 0:
        raise CellError(f"mobile.step = {step}: must be > 0 s")
    span = tw[-1] - tw[0]
    count = int(math.floor(span / step + 1e-9)) + 1
    if count > 100_000:
        raise CellError(f"mobile.step = {step} s gives {count} robot states over {span:g} s; use a larger step")
    return tw[0] + np.arange(count) * step


def robot_states(spec: MobileSpec, times=None) -> RobotStates:
    """Robot states at ``times`` (default :func:`path_times`), eq. 2's q_r per step."""
    times = path_times(spec.waypoint_times, spec.step) if times is None else np.asarray(times, float)
    tw = np.asarray(spec.waypoint_times, float)
    base = np.asarray(spec.base_waypoints, float).reshape(len(tw), 3)
    joints = np.asarray(spec.joint_waypoints, float).reshape(len(tw), -1)
    return RobotStates(times, _smoothstep_path(tw, base, times), _smoothstep_path(tw, joints, times))


def base_matrix(base) -> np.ndarray:
    """World transform T_mr (4, 4) of the robot frame for one platform pose [x, y, θ]."""
    x, y, theta = (float(v) for v in base)
    c, s = math.cos(theta), math.sin(theta)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[0, 3], m[1, 3] = x, y
    return m


def link_poses(model: RobotModel, joints: np.ndarray) -> dict:
    """{link: (T, 4, 4)} transforms mr_T_link in the robot frame for arm configurations
    ``joints`` (T, J) rad (eqs. 1 and 9; the platform is the identity)."""
    from ..cell.robot import link_transforms
    from ..geometry.transforms import pose_matrix

    joints = np.asarray(joints, float).reshape(-1, len(model.joints))
    arm_links = [name for name in model.meshes if name != PLATFORM]
    fk = link_transforms(model.urdf, list(model.joints), joints, arm_links)
    mount = pose_matrix(model.spec.arm_position, model.spec.arm_rpy)
    out = {name: mount[None] @ fk[name] for name in arm_links}
    out[PLATFORM] = np.repeat(np.eye(4)[None], len(joints), axis=0)
    return out


def robot_mesh_at(model: RobotModel, poses: dict, t: int, links=None) -> list:
    """[(vertices (V, 3) in the robot frame, faces (F, 3)), ...] of the links at state ``t``."""
    from ..geometry.transforms import apply

    return [(apply(poses[name][t], model.meshes[name][0]), model.meshes[name][1]) for name in (links or model.links)]


def world_to_robot(base) -> np.ndarray:
    """T_mr⁻¹ (4, 4): brings world points into the robot frame of platform pose [x, y, θ]."""
    return np.linalg.inv(base_matrix(base))


def hazard_samples(model: RobotModel, states: RobotStates, resolution: float, dt: float = 1e-3) -> list:
    """The robot's surface re-sampled at ``resolution`` (m) and moved along the path: per state
    ``(points (m, 3), velocities (m, 3))`` in the robot frame at that state (m, m/s).

    Velocities are world velocities (platform and arm motion together) by central differences
    over ±dt/2 s, rotated into the robot frame: what eq. 18's v_t needs (section 4).
    """
    from ..geometry.transforms import apply
    from .danger import surface_points

    local = {}
    for name in model.links:
        verts, faces = model.meshes[name]
        fid, w = surface_points(verts, faces, resolution)
        local[name] = np.einsum("mk,mkj->mj", w, verts[faces[fid]])
    spec = model.spec
    out = []
    for t in range(len(states)):
        before = robot_states(spec, [states.times[t] - dt / 2])
        after = robot_states(spec, [states.times[t] + dt / 2])
        now = link_poses(model, states.joints[t:t + 1])
        pb, pa = link_poses(model, before.joints), link_poses(model, after.joints)
        wb, wa = base_matrix(before.base[0]), base_matrix(after.base[0])
        rot = base_matrix(states.base[t])[:3, :3]
        pts, vel = [], []
        for name in model.links:
            pts.append(apply(now[name][0], local[name]))
            v_world = (apply(wa @ pa[name][0], local[name]) - apply(wb @ pb[name][0], local[name])) / dt
            vel.append(v_world @ rot)
        out.append((np.concatenate(pts), np.concatenate(vel)))
    return out
