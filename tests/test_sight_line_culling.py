"""The sight-line table skips the lines that cannot reach the hazard; the answer must not change.

:func:`camplace.visibility.sight_lines.occlusion_table` casts a line against a step's hazard only where
the line's brick may meet one of the spheres bounding that hazard
(:func:`~camplace.visibility.sight_lines.reachable_bricks`), merges hazard bodies that never move into
the static scene and merges coincident vertices. Each of these is checked here against a
brute force that casts every line against every triangle.
"""

import numpy as np
import pytest
import trimesh

from conftest import box_body, make_cell

from camplace.visibility import sight_lines
from camplace.cell.cellfile import load_cell
from camplace.geometry.grid import Grid
from camplace.visibility.obstacles import MeshObstacles, VoxelObstacles, _compact, _halves
from camplace.stages import prepare
from camplace.geometry.rays import RayEngine, occluded
from camplace.cell.workcell import MountVolume, TriMesh



def _brute_force_table(cell, support, positions):
    """Every sight line cast against the static meshes and the whole hazard of its step."""
    engine = RayEngine()
    static = engine.scene([(m.vertices, m.faces) for m in cell.static])
    centers = cell.grid.centers_of(support.union)
    out = []
    for t in range(support.steps):
        hazard = engine.scene([(b.vertices[t], b.faces) for b in cell.hazards])
        pu = support.pair_union[support.step_slice(t)]
        clear = np.zeros((len(positions), len(pu)), bool)
        for c, p in enumerate(positions):
            d = centers[pu] - p
            length = np.linalg.norm(d, axis=1)
            unit = (d / np.maximum(length, 1e-12)[:, None]).astype(np.float32)
            o = np.repeat(p[None].astype(np.float32), len(pu), axis=0)
            ok = length <= cell.camera.far
            for scene in (static, hazard):
                if scene is not None:
                    ok &= ~occluded(scene, o, unit, length.astype(np.float32))
            clear[c] = ok
        out.append(clear)
    return out


def _unpacked(table, support):
    return [np.unpackbits(b, axis=1, count=support.step_slice(t).stop - support.step_slice(t).start).astype(bool)
            for t, b in enumerate(table.bits)]


def _thick_cell():
    """Two thick moving links crossing the view, a still base and a table, 6 steps."""
    steps = 6
    swing = [[0.25 * np.cos(2 * np.pi * t / steps), 0.25 * np.sin(2 * np.pi * t / steps), 0.0] for t in range(steps)]
    arm = box_body("arm", (0.5, 0.5, 0.55), (0.5, 0.12, 0.12), steps, swing)
    lift = box_body("lift", (0.5, 0.5, 0.3), (0.15, 0.15, 0.2), steps, [[0, 0, 0.05 * t] for t in range(steps)])
    base = box_body("base", (0.5, 0.5, 0.1), (0.3, 0.3, 0.2), steps)
    table = TriMesh("table", *(np.asarray(a) for a in (trimesh.creation.box((0.3, 0.3, 0.05)).vertices + [0.15, 0.8, 0.3],
                                                        trimesh.creation.box((0.3, 0.3, 0.05)).faces)))
    grid = Grid.from_bounds((-0.1, -0.1, 0.0), (1.1, 1.1, 1.0), 0.1)
    mounts = (MountVolume("ceiling", (0.0, 0.0, 1.6), (1.0, 1.0, 1.6), 0.25),
              MountVolume("side", (-0.8, 0.2, 0.4), (-0.8, 0.8, 1.2), 0.3))
    return make_cell([arm, lift, base], grid=grid, steps=steps, static=(table,), mount_volumes=mounts)


@pytest.mark.parametrize("cell_name", ["thick", "arm2"])
def test_culled_table_equals_casting_every_line(cell_name, data_dir):
    cell = _thick_cell() if cell_name == "thick" else load_cell(data_dir / "arm2_cell.toml")
    prepared = prepare(cell, trace_candidates=False)
    positions = prepared.candidates
    table = sight_lines.occlusion_table(cell, prepared.support, positions, threads=2, block=7)
    reference = _brute_force_table(cell, prepared.support, positions)
    got = _unpacked(table, prepared.support)
    blocked = sum(int((~r).sum()) for r in reference)
    assert blocked > 0          # the case must have blocked lines to get wrong
    for t, (g, r) in enumerate(zip(got, reference)):
        assert np.array_equal(g, r), f"step {t}: {int((g != r).sum())} lines differ"


def test_culling_skips_most_lines_on_the_thick_cell(monkeypatch):
    """The spheres must rule lines out (else the speed-up is gone): count what reaches Embree."""
    cell = _thick_cell()
    prepared = prepare(cell, trace_candidates=False)
    cast = []
    real = sight_lines.occluded

    def counting(scene, origins, dirs, lengths):
        cast.append(len(origins))
        return real(scene, origins, dirs, lengths)

    monkeypatch.setattr(sight_lines, "occluded", counting)
    sight_lines.occlusion_table(cell, prepared.support, prepared.candidates, threads=1)
    static_lines = len(prepared.candidates) * len(prepared.support.union)
    hazard_lines = sum(cast) - cast[0] if cast else 0
    all_hazard_lines = len(prepared.candidates) * prepared.support.pairs
    assert cast[0] <= static_lines
    assert 0 < hazard_lines < 0.8 * all_hazard_lines


def _segment_meets_sphere(c, x, centre, radius):
    d = x - c
    s = np.clip(np.dot(centre - c, d) / np.dot(d, d), 0.0, 1.0)
    return np.linalg.norm(c + s * d - centre) <= radius


def test_reachable_bricks_never_drops_a_line_that_meets_a_sphere():
    """Random bricks, spheres and cameras (also inside a brick or a sphere): every segment that
    meets a sphere must belong to a brick reported reachable at that step."""
    rng = np.random.default_rng(7)
    for trial in range(40):
        k, g, steps = 6, 3, 2
        mid = rng.uniform(-1, 1, (k, 3))
        radius = rng.uniform(0.01, 0.4, k)
        spheres = np.zeros((steps, g, 4))
        spheres[..., :3] = rng.uniform(-1, 1, (steps, g, 3))
        spheres[..., 3] = rng.uniform(0.02, 0.5, (steps, g))
        spheres[1, -1, 3] = -1.0                      # a padding row never counts
        cams = rng.uniform(-2, 2, (5, 3))
        cams[0] = mid[0] + 0.5 * radius[0] * rng.normal(size=3) / 3   # inside brick 0's ball
        cams[1] = spheres[0, 0, :3]                                    # inside a sphere
        reach = sight_lines.reachable_bricks(cams, mid, radius, spheres)
        for ci, c in enumerate(cams):
            for b in range(k):
                dirs = rng.normal(size=(60, 3))
                pts = mid[b] + radius[b] * rng.uniform(0, 1, (60, 1)) ** (1 / 3) * dirs / np.linalg.norm(dirs, axis=1)[:, None]
                for t in range(steps):
                    meets = any(_segment_meets_sphere(c, x, spheres[t, s, :3], spheres[t, s, 3])
                                for x in pts for s in range(g) if spheres[t, s, 3] >= 0)
                    if meets:
                        assert reach[ci, b, t], (trial, ci, b, t)


def test_reachable_bricks_rules_out_lines_far_from_the_hazard():
    """A sphere behind the camera, or beyond the brick, rules the brick out."""
    mid = np.array([[0.0, 0.0, 0.0]])
    radius = np.array([0.1])
    cams = np.array([[0.0, 0.0, 2.0]])
    behind = np.array([[[0.0, 0.0, 3.0, 0.2]]])
    beyond = np.array([[[0.0, 0.0, -1.0, 0.2]]])
    between = np.array([[[0.0, 0.05, 1.0, 0.2]]])
    assert not sight_lines.reachable_bricks(cams, mid, radius, behind)[0, 0, 0]
    assert not sight_lines.reachable_bricks(cams, mid, radius, beyond)[0, 0, 0]
    assert sight_lines.reachable_bricks(cams, mid, radius, between)[0, 0, 0]


def test_hazard_spheres_contain_every_triangle():
    """Points all over every triangle (not only its corners) lie in some sphere of its step: a
    triangle whose corners fall in different halves must not slip between the two spheres."""
    cell = _thick_cell()
    obstacles = MeshObstacles(cell)
    rng = np.random.default_rng(3)
    for t in range(cell.steps):
        spheres = obstacles.hazard_spheres(t)
        for body in cell.hazards:
            if body.name == "base":          # still: part of the static scene, no sphere needed
                continue
            tri = body.vertices[t][body.faces]                       # (F, 3, 3)
            w = rng.dirichlet(np.ones(3), size=(len(tri), 50))       # (F, 50, 3)
            pts = np.einsum("fsk,fkc->fsc", w, tri).reshape(-1, 3)
            inside = (np.linalg.norm(pts[:, None] - spheres[None, :, :3], axis=2) <= spheres[None, :, 3]).any(axis=1)
            assert inside.all(), (t, body.name)


def test_still_bodies_join_the_static_scene():
    cell = _thick_cell()
    obstacles = MeshObstacles(cell)
    assert obstacles.static is not None
    moving = [parts for parts in obstacles._hazard_parts(0)]
    assert len(moving) == 2                       # arm and lift; the base stands still
    assert len(obstacles.hazard_spheres(0)) >= 2


def test_compact_merges_vertices_only_when_they_coincide_at_every_step():
    tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    moving_together = np.stack([tri, tri + 1.0])
    kept, new_faces = _compact(moving_together, faces)
    assert kept is not None and len(kept) == 4
    assert np.array_equal(moving_together[:, kept][:, new_faces], moving_together[:, faces])
    apart = moving_together.copy()
    apart[1, 3] += 0.5                            # vertex 3 leaves vertex 1 at step 1
    kept, new_faces = _compact(apart, faces)
    assert kept is None and new_faces is faces


def test_halves_give_every_face_to_one_group():
    box = trimesh.creation.box((1.0, 0.1, 0.1))
    verts = np.asarray(box.vertices)[None]
    groups = _halves(verts, np.asarray(box.faces))
    assert len(groups) == 2
    assert set(np.concatenate(groups)) == set(range(len(box.vertices)))


def test_voxel_obstacles_culled_table_equals_unculled(monkeypatch):
    """``voxel`` visibility (27 samples, obstacle-voxel faces) gives the same table with and
    without the sphere test."""
    cell = _thick_cell()
    prepared = prepare(cell, trace_candidates=False)
    geometry = VoxelObstacles(cell, prepared.occupancy)
    culled = sight_lines.occlusion_table(cell, prepared.support, prepared.candidates, threads=2, geometry=geometry)
    monkeypatch.setattr(sight_lines, "reachable_bricks",
                        lambda pos, mid, radius, spheres: np.ones((len(pos), len(mid), spheres.shape[0]), bool))
    geometry = VoxelObstacles(cell, prepared.occupancy)
    full = sight_lines.occlusion_table(cell, prepared.support, prepared.candidates, threads=2, geometry=geometry)
    for a, b in zip(culled.bits, full.bits):
        assert np.array_equal(a, b)


def test_a_scene_asked_for_by_two_threads_is_built_once():
    import threading

    cell = _thick_cell()
    obstacles = MeshObstacles(cell, keep=True)
    builds = []
    real = obstacles.engine.scene
    started = threading.Event()

    def slow(parts):
        builds.append(1)
        started.set()
        threading.Event().wait(0.2)            # the other thread asks while this one builds
        return real(parts)

    obstacles.engine.scene = slow
    got = []
    first = threading.Thread(target=lambda: got.append(obstacles.hazard_scene(2)))
    first.start()
    started.wait()
    got.append(obstacles.hazard_scene(2))
    first.join()
    assert len(builds) == 1 and got[0] is got[1]


def test_parallel_step_scoring_is_bit_identical(data_dir):
    cell = load_cell(data_dir / "arm2_cell.toml")
    prepared = prepare(cell)
    rng = np.random.default_rng(0)
    weights = rng.uniform(0, 1, prepared.support.pairs) * (rng.uniform(size=prepared.support.pairs) > 0.3)
    from camplace.cell.camera import look_at_all

    poses = look_at_all(prepared.candidates, cell.grid.centers_of(prepared.support.union).mean(axis=0))
    one = sight_lines.score_orientations(cell, prepared.support, prepared.table, [poses], weights, 0.0, threads=1)
    many = sight_lines.score_orientations(cell, prepared.support, prepared.table, [poses], weights, 0.0, threads=3)
    assert one.any()
    assert np.array_equal(one, many)
