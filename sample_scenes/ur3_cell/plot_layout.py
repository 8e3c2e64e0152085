"""Draw the UR3 sample cell: docs/images/ur3_cell_layout.png.

Top, front and side views plus a 3D view of the table, stations A/B, feeder C,
the robot's swept silhouette (collision meshes + screwdriver over the whole
cycle), the tool-tip path, the voxel grid bounds, the mount volumes and the
operator's access plane.  Everything is read from cell.toml and the station
targets in make_waypoints.py, so the figure shows what the planner gets.

    .venv/bin/python sample_scenes/ur3_cell/plot_layout.py [output.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

import make_waypoints as mw  # noqa: E402

OUT = mw.CELL_DIR.parents[1] / "docs" / "images" / "ur3_cell_layout.png"
COLORS = {"table": "#d9c8a9", "station_A": "#4c72b0", "station_B": "#55a868", "feeder_C": "#c44e52"}
MOUNT_COLOR = "#7f7f7f"
PLANE_COLOR = "#ff9f1c"


def link_hulls(res):
    """Per collision node: (node, hull vertices, hull faces) in the node's frame."""
    scene = res["urdf"].collision_scene
    out = []
    for node in scene.graph.nodes_geometry:
        hull = scene.geometry[scene.graph.get(node)[1]].convex_hull
        out.append((node, np.asarray(hull.vertices), np.asarray(hull.faces)))
    return out


def posed_hulls(res, q):
    """World (vertices, faces) of every collision hull and of the tool at joint vector q."""
    import trimesh

    urdf, T_base = res["urdf"], res["T_base"]
    urdf.update_cfg(dict(zip(mw.JOINTS, q)))
    out = []
    for node, v, f in link_hulls(res):
        T = T_base @ urdf.collision_scene.graph.get(node)[0]
        out.append((v @ T[:3, :3].T + T[:3, 3], f))
    tool = trimesh.creation.cylinder(radius=mw.TOOL_RADIUS, height=mw.TOOL_LENGTH, sections=24)
    tool.apply_translation([0, 0, mw.TOOL_LENGTH / 2])
    Tf = T_base @ urdf.get_transform(mw.FLANGE, urdf.base_link)
    out.append((np.asarray(tool.vertices) @ Tf[:3, :3].T + Tf[:3, 3], np.asarray(tool.faces)))
    return out


def silhouette(ax, res, a, b, every=5, color="0.78"):
    """Swept silhouette: the 2D hull of every link hull at every `every`-th sample, opaque."""
    from matplotlib.collections import PolyCollection
    from scipy.spatial import ConvexHull

    polys = []
    for q in res["qsamp"][::every]:
        for v, _ in posed_hulls(res, q):
            p2 = v[:, [a, b]]
            polys.append(p2[ConvexHull(p2).vertices])
    ax.add_collection(PolyCollection(polys, facecolor=color, edgecolor=color, lw=0.3, zorder=2))


def rect(ax, lo, hi, a, b, **kw):
    ax.add_patch(Rectangle((lo[a], lo[b]), hi[a] - lo[a], hi[b] - lo[b], **kw))


def box_faces(lo, hi):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
    idx = [[0, 1, 2, 3], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 3, 7, 4]]
    return [v[i] for i in idx]


def view(ax, a, b, res, cell, title):
    """One orthographic view on world axes a (horizontal) and b (vertical)."""
    names = "xyz"
    g = cell["grid"]
    # boxes, drawn far-to-near is not needed in orthographic outline style
    for st in cell["static"]:
        lo, hi = st["min"], st["max"]
        if st["name"] == "table" and b == 2:
            lo = [lo[0], lo[1], hi[2] - 0.03]  # only the top slab matters in side views
        rect(ax, lo, hi, a, b, facecolor=COLORS[st["name"]], edgecolor="k", lw=0.8,
             alpha=0.9 if st["name"] != "table" else 0.6, zorder=1 if st["name"] == "table" else 4)
    labels = {}
    for mv in cell["mount_volumes"]:
        n, _ = mw.candidate_count(mv["min"], mv["max"], mv["spacing"])
        rect(ax, mv["min"], mv["max"], a, b, facecolor=MOUNT_COLOR, edgecolor="k", alpha=0.35, hatch="..", zorder=3)
        c = (np.array(mv["min"]) + np.array(mv["max"])) / 2
        labels.setdefault((round(c[a], 3), round(c[b], 3)), []).append(f"'{mv['name']}' ({n})")
    for (ca, cb), volumes in labels.items():
        ax.annotate("mount\n" + "\n".join(volumes), (ca, cb), ha="center", va="center", fontsize=7,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85), zorder=9)
    rect(ax, g["min"], g["max"], a, b, fill=False, edgecolor="purple", ls="--", lw=1.2, zorder=5)
    silhouette(ax, res, a, b)
    tip = res["tip_path"]
    sc = ax.scatter(tip[:, a], tip[:, b], c=res["ts"], cmap="viridis", s=3, zorder=6)
    for s in mw.STATIONS:
        p = mw.work_point(s)
        ax.plot(p[a], p[b], "k+", ms=8, zorder=7)
        off = {"A": (-0.06, 0.03), "B": (0.04, 0.03), "C": (0.04, 0.03)}[s]
        ax.text(p[a] + off[0], p[b] + off[1], s, fontsize=11, weight="bold", zorder=8)
    base = mw.BASE_POSITION
    ax.plot(base[a], base[b], "ko", ms=5, zorder=7)
    for ap in cell["access_planes"]:
        p, n = np.array(ap["point"]), np.array(ap["normal"], float)
        n = n / np.linalg.norm(n)
        if abs(n[a]) < 1e-9 and abs(n[b]) < 1e-9:
            continue
        tangent = np.array([-n[b], n[a]])
        if np.linalg.norm(tangent) > 0:
            q = np.array([p[a], p[b]])
            seg = np.array([q - 2 * tangent, q + 2 * tangent])
            ax.plot(seg[:, 0], seg[:, 1], color=PLANE_COLOR, lw=2.5, zorder=6)
            far = q + ap["l_max"] * np.array([n[a], n[b]])
            seg = np.array([far - 2 * tangent, far + 2 * tangent])
            ax.plot(seg[:, 0], seg[:, 1], color=PLANE_COLOR, lw=1, ls=":", zorder=6)
            ax.annotate("", q + 0.25 * np.array([n[a], n[b]]), q,
                        arrowprops=dict(arrowstyle="->", color=PLANE_COLOR, lw=2), zorder=7)
            ax.text(q[0] + 0.02 + 0.12 * n[a], q[1] - 0.06 + 0.12 * n[b], "access plane", color="#c46f00", fontsize=8)
    if (a, b) == (0, 1):
        ax.text(-0.55, -0.62, "operator stands here", fontsize=8, style="italic", color="#c46f00")
    ax.set_xlabel(f"{names[a]} (m)")
    ax.set_ylabel(f"{names[b]} (m)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    lo = np.minimum(np.array(g["min"]), np.min([m["min"] for m in cell["mount_volumes"]], axis=0)) - 0.1
    hi = np.maximum(np.array(g["max"]), np.max([m["max"] for m in cell["mount_volumes"]], axis=0)) + 0.1
    if b == 2:
        lo[2] = 0.6
    ax.set_xlim(lo[a], hi[a])
    ax.set_ylim(lo[b], hi[b])
    ax.grid(alpha=0.3)
    return sc


def view3d(ax, res, cell):
    for st in cell["static"]:
        lo, hi = list(st["min"]), st["max"]
        if st["name"] == "table":
            lo[2] = hi[2] - 0.03
        ax.add_collection3d(Poly3DCollection(box_faces(lo, hi), facecolor=COLORS[st["name"]], edgecolor="k",
                                             lw=0.3, alpha=0.5 if st["name"] == "table" else 0.9))
    for mv in cell["mount_volumes"]:
        ax.add_collection3d(Poly3DCollection(box_faces(mv["min"], mv["max"]), facecolor=MOUNT_COLOR,
                                             edgecolor="k", lw=0.3, alpha=0.25))
    g = cell["grid"]
    for f in box_faces(g["min"], g["max"]):
        loop = np.vstack([f, f[:1]])
        ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color="purple", ls="--", lw=0.6)
    # robot at the A_screw pose, as its collision points
    k = int(np.argmin(np.abs(res["ts"] - res["times"][res["labels"].index("A_screw")])))
    for v, f in posed_hulls(res, res["qsamp"][k]):
        ax.add_collection3d(Poly3DCollection(v[f], facecolor="0.55", edgecolor="none", alpha=0.9))
    tip = res["tip_path"]
    ax.scatter(tip[:, 0], tip[:, 1], tip[:, 2], c=res["ts"], cmap="viridis", s=2)
    for ap in cell["access_planes"]:
        p = np.array(ap["point"])
        xs = np.array([g["min"][0], g["max"][0]])
        zs = np.array([g["min"][2], g["max"][2]])
        X, Z = np.meshgrid(xs, zs)
        ax.plot_surface(X, np.full_like(X, p[1]), Z, color=PLANE_COLOR, alpha=0.25)
    for s in mw.STATIONS:
        p = mw.work_point(s)
        ax.text(p[0], p[1], p[2] + 0.04, s, fontsize=10, weight="bold")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_xlim(-1.0, 1.0)
    ax.set_ylim(-0.8, 0.8)
    ax.set_zlim(0.6, 2.0)
    ax.set_box_aspect((2.0, 1.6, 1.4))
    ax.view_init(elev=22, azim=-60)
    ax.set_title("3D view (robot shown at A_screw)", fontsize=10)


def main(out=OUT):
    res = mw.analyse()
    cell = mw.read_cell(mw.CELL_FILES[0])
    fig = plt.figure(figsize=(15, 12.5))
    gs = fig.add_gridspec(3, 2, height_ratios=[1.15, 1.0, 0.04], hspace=0.28, wspace=0.12)
    ax1 = fig.add_subplot(gs[0, 0])
    sc = view(ax1, 0, 1, res, cell, "top view (operator below the table's front edge y = -0.4, facing +y)")
    ax2 = fig.add_subplot(gs[0, 1], projection="3d")
    view3d(ax2, res, cell)
    ax3 = fig.add_subplot(gs[1, 0])
    view(ax3, 0, 2, res, cell, "front view (from the operator, looking +y)")
    ax4 = fig.add_subplot(gs[1, 1])
    view(ax4, 1, 2, res, cell, "side view (from +x; operator on the left)")
    cax = fig.add_subplot(gs[2, :])
    cb = fig.colorbar(sc, cax=cax, orientation="horizontal")
    cb.set_label("cycle time along the tool-tip path (s): C 0-1.7, A 3.7-5.9, C 7.9-9.6, B 10.7-12.9, period 14")
    fig.suptitle("UR3 sample cell (cell.toml): light grey = robot + screwdriver swept over the cycle; "
                 "purple dashed = voxel grid; hatched = mount volumes (candidates); orange = access plane "
                 "(arrow = normal, dotted = l_max)", fontsize=10, y=0.995)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
