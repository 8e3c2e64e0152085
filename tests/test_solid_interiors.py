"""Solid interiors: voxels inside a link or a static solid are occupied, whatever the mesh format.

STL files come back from ``trimesh.load(process=False)`` with three vertices per triangle, DAE/OBJ
files with duplicated vertices along seams; a closedness test that matches edges by vertex number
calls all of them open and leaves their interiors free (and important). These tests build such
meshes by hand, and check the sample cells: at every step no free voxel enclosed by hazard or
static solid carries importance, and every voxel centre inside a closed link mesh is occupied.
"""

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from camplace.cell.cellfile import load_cell
from camplace.geometry.grid import Grid
from camplace.geometry.occupancy import hazard_material_points, interior_lattice, solid_parts, static_occupancy
from camplace.stages import importance_for, prepare
from camplace.cell.workcell import HazardBody, TriMesh

SCENES = Path(__file__).resolve().parents[1] / "sample_scenes"
COARSE_CELLS = [SCENES / "ur3_cell" / "cell_coarse.toml", SCENES / "panda_cell" / "cell_coarse.toml"]


def unmerged(mesh):
    """STL-style copy: every triangle has its own three vertices."""
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces)].reshape(-1, 3)
    return v, np.arange(len(v)).reshape(-1, 3)


def seamed_cylinder(radius=0.2, height=0.5, sections=24, jitter=1e-9):
    """DAE/OBJ-style cylinder: caps and side have their own vertices (a seam at each rim), and
    the duplicates are off by ``jitter`` m, as after a float32 round trip."""
    rng = np.random.default_rng(0)
    phi = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ring = np.column_stack([radius * np.cos(phi), radius * np.sin(phi)])
    z0, z1 = -height / 2, height / 2
    verts, faces = [], []

    def add(points):
        start = sum(len(p) for p in verts)
        verts.append(np.asarray(points, float) + rng.uniform(-jitter, jitter, (len(points), 3)))
        return start

    b = add(np.column_stack([ring, np.full(sections, z0)]))            # side, bottom rim
    t = add(np.column_stack([ring, np.full(sections, z1)]))            # side, top rim
    for i in range(sections):
        j = (i + 1) % sections
        faces += [[b + i, b + j, t + j], [b + i, t + j, t + i]]
    cb = add(np.vstack([[0, 0, z0], np.column_stack([ring, np.full(sections, z0)])]))   # bottom cap
    ct = add(np.vstack([[0, 0, z1], np.column_stack([ring, np.full(sections, z1)])]))   # top cap
    for i in range(sections):
        j = (i + 1) % sections
        faces += [[cb, cb + 1 + j, cb + 1 + i], [ct, ct + 1 + i, ct + 1 + j]]
    return np.vstack(verts), np.array(faces)


def occupied_static(vertices, faces, voxel=0.1, pad=0.2):
    lo, hi = vertices.min(0) - pad, vertices.max(0) + pad
    grid = Grid.from_bounds(tuple(lo), tuple(hi), voxel)
    return grid, static_occupancy(grid, [TriMesh("part", vertices, faces)])


def inside_centres(grid, vertices, faces):
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    assert mesh.is_watertight
    return mesh.contains(grid.flat_centers()).reshape(grid.shape)


@pytest.mark.parametrize("shape", ["box", "cylinder"])
def test_stl_style_solid_is_filled(shape):
    mesh = (trimesh.creation.box(extents=(0.62, 0.45, 0.51)) if shape == "box"
            else trimesh.creation.cylinder(radius=0.27, height=0.6, sections=32))
    v, f = unmerged(mesh)
    assert len(v) == 3 * len(f)
    parts = solid_parts(v, f)
    assert len(parts.parts) == 1 and parts.closed_faces.all()
    grid, occ = occupied_static(v, f)
    inside = inside_centres(grid, v, f)
    assert inside.sum() >= 8                      # deep interior voxels exist: the test can fail
    assert occ[inside].all()
    # Points of the lattice lie inside the solid and fill its volume.
    pts = interior_lattice(v, f, 0.05)
    assert trimesh.Trimesh(v, f, process=True).contains(pts).all()
    assert len(pts) * 0.05 ** 3 == pytest.approx(mesh.volume, rel=0.15)


def test_seamed_dae_style_mesh_is_filled_and_winding_does_not_matter():
    v, f = seamed_cylinder()
    assert not trimesh.Trimesh(v, f, process=False).is_watertight    # by vertex number it is open
    for faces in (f, f[:, ::-1]):                                   # outward and inward winding
        parts = solid_parts(v, faces)
        assert len(parts.parts) == 1 and parts.closed_faces.all()
        grid, occ = occupied_static(v, faces)
        c = grid.flat_centers()                      # centres inside the inscribed round cylinder
        inside = ((np.hypot(c[:, 0], c[:, 1]) < 0.2 * np.cos(np.pi / 24)) & (np.abs(c[:, 2]) < 0.25)).reshape(grid.shape)
        assert inside.sum() >= 8 and occ[inside].all()


def test_obj_round_trip_is_filled(tmp_path):
    v, f = unmerged(trimesh.creation.icosphere(subdivisions=2, radius=0.3))
    path = tmp_path / "part.obj"
    trimesh.Trimesh(v, f, process=False).export(path)
    loaded = trimesh.load(path, force="mesh", process=False)
    lv, lf = np.asarray(loaded.vertices, float), np.asarray(loaded.faces)
    grid, occ = occupied_static(lv, lf)
    inside = inside_centres(grid, lv, lf)
    assert inside.sum() >= 8 and occ[inside].all()


def test_link_with_several_components_fills_each_closed_one():
    """One link mesh = two closed STL bodies + an open sheet: both bodies are solid, the sheet stays
    a surface, and nothing between the bodies is filled."""
    a = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    b = trimesh.creation.cylinder(radius=0.2, height=0.5, sections=24)
    b.apply_translation((1.0, 0, 0))
    sheet = trimesh.Trimesh([[0, 1, 0], [1, 1, 0], [1, 1.5, 0]], [[0, 1, 2]])
    parts = [unmerged(m) for m in (a, b, sheet)]
    v = np.vstack([p[0] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    f = np.vstack([p[1] + o for p, o in zip(parts, offsets)])
    solids = solid_parts(v, f)
    assert len(solids.parts) == 2
    assert solids.closed_faces.sum() == len(a.faces) + len(b.faces)
    body = HazardBody("link", v[None], f)
    grid = Grid.from_bounds((-0.4, -0.4, -0.4), (1.4, 1.8, 0.4), 0.1)
    pts = hazard_material_points(body, 0.05)[0]
    idx, ok = grid.index_of(pts)
    occ = np.zeros(grid.shape, bool)
    occ[tuple(idx[ok].T)] = True
    for m in (a, b):
        inside = m.contains(grid.flat_centers()).reshape(grid.shape)
        assert inside.sum() >= 8 and occ[inside].all()
    gap = grid.index_of(np.array([[0.5, 0.0, 0.0]]))[0][0]          # between the two bodies
    assert not occ[tuple(gap)]


# ------------------------------------------------------------------ sample cells
def _enclosed(free):
    """Free voxels not reachable from the grid boundary through free voxels (6-neighbour BFS)."""
    reach = np.zeros_like(free)
    border = np.zeros_like(free)
    border[0], border[-1], border[:, 0], border[:, -1], border[:, :, 0], border[:, :, -1] = (True,) * 6
    reach |= free & border
    while True:
        grow = reach.copy()
        for axis in range(3):
            for shift in (1, -1):
                moved = np.roll(reach, shift, axis=axis)
                edge = [slice(None)] * 3
                edge[axis] = 0 if shift == 1 else -1
                moved[tuple(edge)] = False
                grow |= moved
        grow &= free
        if np.array_equal(grow, reach):
            return free & ~reach
        reach = grow


def _inside_closed_links(cell):
    """(T, nx, ny, nz): voxel centres inside a hazard body whose merged mesh is watertight (trimesh)."""
    centres = cell.grid.flat_centers()
    out = np.zeros((cell.steps, len(centres)), bool)
    for body in cell.hazards:
        for t in range(cell.steps):
            mesh = trimesh.Trimesh(body.vertices[t], body.faces, process=True)
            if not mesh.is_watertight:
                continue
            lo, hi = mesh.bounds
            near = np.all((centres >= lo) & (centres <= hi), axis=1)
            if near.any():
                out[t, near] |= mesh.contains(centres[near])
    return out.reshape((cell.steps,) + tuple(cell.grid.shape))


def _check_cell(cell):
    prepared = prepare(cell, trace_candidates=False)
    k = importance_for(prepared).importance
    occ = prepared.occupancy
    inside = _inside_closed_links(cell)
    assert not (inside & ~occ.occupied).any(), "voxel centres inside a closed link are free"
    for t in range(cell.steps):
        enclosed = _enclosed(~(occ.occupied[t] | occ.static_occupied))
        assert not k[t][enclosed].any(), (t, int(enclosed.sum()))
    return inside, occ


@pytest.mark.parametrize("path", COARSE_CELLS, ids=lambda p: p.parent.name)
def test_sample_cells_have_no_free_important_voxels_inside_solids(path):
    cell = load_cell(path, {"threads": 2})
    _check_cell(cell)


def test_panda_links_at_fine_voxels_are_solid(tmp_path):
    """The Panda cell at its full 0.05 m voxels (5 steps only, for speed): its STL links are thick
    enough to enclose voxels, which the old edge-by-vertex-number test left free."""
    text = (SCENES / "panda_cell" / "cell.toml").read_text()
    text = re.sub(r"(?m)^step = [0-9.]+", "step = 2.0", text)
    path = tmp_path / "panda_fine.toml"
    path.write_text(text)
    cell = load_cell(path, {"threads": 2})
    assert cell.steps == 5 and cell.grid.voxel_size == pytest.approx(0.05)
    inside, occ = _check_cell(cell)
    assert inside.sum() > 50                      # many voxel centres lie inside links: the check bites
