"""Mobile manipulators and human visibility (Stähr et al. 2014): danger field values, the cell
sets of one and two sensors, the search against exhaustive enumeration, sensors riding on
their link, a hidden human, the cell file's refusals and the command line."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from camplace.mobile.danger import DangerParams, check_danger, danger_field, thin_points
from camplace.errors import CellError
from camplace.mobile.human_visibility import (
    box_bins,
    bundle_directions,
    direction_bins,
    pose_sets,
    set_summary,
)
from camplace.mobile.cell import parse_mobile_cell, parse_mobile_data
from camplace.mobile.search import (
    SearchInput,
    best_partial,
    check_weights,
    exhaustive,
    full_cover,
    greedy,
    pair_cover,
    plan_sensors,
)

TINY = Path(__file__).parent / "data" / "mobile_tiny" / "cell.toml"


# ----------------------------------------------------------------------------- danger field
def test_danger_field_matches_hand_computed_values():
    p = DangerParams(k1=1.0, k2=2.0, gamma=1.5)
    src, vel = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]])
    pts = np.array([[2.0, 0.0, 0.0],     # ahead: cos = 1 → 2·1·2.5/4 + 1/2 = 1.75
                    [0.0, 2.0, 0.0],     # beside: cos = 0 → 2·1·1.5/4 + 1/2 = 1.25
                    [-1.0, 0.0, 0.0]])   # behind: cos = −1 → 2·1·0.5/1 + 1/1 = 2.0
    np.testing.assert_allclose(danger_field(pts, src, vel, p), [1.75, 1.25, 2.0], rtol=1e-6)
    # A source at rest has only the static term; two sources add (eq. 19).
    two = danger_field(np.array([[3.0, 4.0, 0.0]]), np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]),
                       np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]), p)
    # second source: d = 4, v = (0, 2, 0) along r − r_t → 2·2·2.5/16 + 1/4 = 0.875; first: 1/5
    np.testing.assert_allclose(two, [0.2 + 0.875], rtol=1e-6)
    # On the source the distance is clamped: k1/d_min + k2 γ |v| / d_min² (no direction there).
    np.testing.assert_allclose(danger_field(np.zeros((1, 3)), src, vel, p, min_distance=0.1),
                               [1.0 / 0.1 + 2.0 * 1.5 / 0.01], rtol=1e-5)


def test_danger_field_agrees_with_a_direct_sum_of_eq_18():
    rng = np.random.default_rng(3)
    pts, src, vel = rng.uniform(-2, 2, (700, 3)), rng.uniform(-0.5, 0.5, (90, 3)), rng.normal(size=(90, 3))
    p = DangerParams(k1=0.7, k2=1.3, gamma=2.0)
    d = pts[:, None, :] - src[None]
    n = np.linalg.norm(d, axis=2)
    speed = np.linalg.norm(vel, axis=1)
    cos = np.einsum("ijk,jk->ij", d, vel) / (n * speed)
    ref = (p.k2 * speed * (p.gamma + cos) / n ** 2 + p.k1 / n).sum(axis=1)
    np.testing.assert_allclose(danger_field(pts, src, vel, p, min_distance=1e-9), ref, rtol=1e-5)


def test_danger_parameters_are_checked():
    with pytest.raises(CellError, match="gamma = 0.5: must be >= 1"):
        check_danger(DangerParams(gamma=0.5))
    with pytest.raises(CellError, match="both 0"):
        check_danger(DangerParams(k1=0.0, k2=0.0))


def test_thinning_keeps_one_point_per_cube():
    pts = np.array([[0.01, 0.01, 0.01], [0.02, 0.02, 0.02], [0.5, 0.5, 0.5], [0.03, 0.04, 0.02]])
    keep = thin_points(pts, 0.05)
    assert keep.tolist() == [1, 2]          # (0.02, 0.02, 0.02) is nearest its cube's centre (0.025, …)


# ----------------------------------------------------------------------------- ray bundle
def test_bundle_bins_round_trip_and_box_bins_cover_the_box():
    for r in (3, 16):
        d = bundle_directions(r)
        assert direction_bins(d, r).tolist() == list(range(6 * r * r))
    rng = np.random.default_rng(0)
    lo, hi = np.array([1.0, -0.3, -0.8]), np.array([1.6, 0.4, 0.9])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    inside = rng.uniform(lo, hi, (5000, 3))
    bins = box_bins(corners, 24)
    assert np.isin(direction_bins(inside, 24), bins).all()


# ----------------------------------------------------------------------------- the tiny cell
@pytest.fixture(scope="module")
def tiny():
    from camplace.mobile.pipeline import prepare_world

    spec = parse_mobile_cell(TINY)
    return spec, prepare_world(spec)


def _sensor_scenes(world, sensors):
    from camplace.mobile.pipeline import with_candidates
    from camplace.mobile.mounts import Candidates

    k = len(sensors)
    cand = Candidates(np.asarray([s[0] for s in sensors]), np.asarray([s[1] for s in sensors], float),
                      np.zeros((k, 3)), np.asarray([s[2] for s in sensors], float), np.zeros((k, 3)))
    return with_candidates(world, cand), [i * k + i for i in range(k)]


def _looking(forward, up=(0.0, 0.0, 1.0)):
    """Rotation (columns x, y, z) of a sensor looking along ``forward`` (local −Z) with +Y ≈ up."""
    f = np.asarray(forward, float) / np.linalg.norm(forward)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return np.column_stack([x, y, -f])


def test_one_and_two_sensors_cell_sets(tiny):
    _, world = tiny
    front = ("platform", (0.42, 0.0, 0.9 - 0.6 + 0.6), _looking((1.0, 0.0, 0.0)))   # above the platform, towards the human
    back = ("platform", (-0.42, 0.0, 0.3), _looking((-1.0, 0.0, 0.0)))              # on the back face, away from it
    scenes, poses = _sensor_scenes(world, [front, back])
    cfg = scenes.configs[0]
    s_front, s_back = (pose_sets(scenes, p) for p in poses)
    h = len(cfg.cells)
    assert h > 0
    # The front sensor sees every human cell (HV = H, HS = ∅); the back one none (HS = H).
    assert s_front.hv.sum() == h and s_back.hv.sum() == 0
    grid = scenes.grid
    centres = scenes.centres
    fa_f, fa_b = s_front.fa[0], s_back.fa[0]
    # FA never holds human, robot or environment cells (eq. 13).
    assert not fa_f[cfg.cells].any() and not fa_b[cfg.cells].any()
    assert not (fa_f & scenes.states[0].occupied).any()
    # The front sensor's free area lies ahead of it, the back sensor's behind the platform.
    assert np.all(centres[fa_f, 0] > 0.42 - 1e-9) and np.all(centres[fa_b, 0] < -0.42 + 1e-9)
    # On the optical axis: the cell 0.6 m ahead is free and seen; the cell straight behind the
    # human's torso (same ray) is shadowed by the human, so not free area.
    origin = np.array([0.42, 0.0, 0.9])
    ahead = np.ravel_multi_index(tuple(grid.index_of((origin + [0.6, 0, 0])[None])[0][0]), grid.shape)
    behind = np.ravel_multi_index(tuple(grid.index_of(np.array([[1.95, 0.0, 0.9]]))[0][0]), grid.shape)
    assert fa_f[ahead] and not fa_f[behind]
    # Two sensors (eqs. 16–17, read as union / intersection): HS_s = HS_1 ∩ HS_2, FA_s = FA_1 ∪ FA_2.
    w_hs, w_fa = 1e9, 1.0
    one = set_summary(scenes, [s_back], w_hs, w_fa)["configurations"][0]
    both = set_summary(scenes, [s_front, s_back], w_hs, w_fa)
    row = both["configurations"][0]
    assert one["HS"] == h and row["HS"] == 0 and row["HV"] == h
    assert row["FA"] == int((fa_f | fa_b).sum()) == int(fa_f.sum() + fa_b.sum())   # disjoint here
    ksdf = scenes.states[0].ksdf
    expected = (w_hs * 0.0 - w_fa * ksdf[fa_f | fa_b].sum()) / (len(scenes.configs) * scenes.cells)
    assert both["cost"] == pytest.approx(expected, rel=1e-12)


def test_a_sensor_on_a_link_moves_with_it():
    from camplace.mobile.robot import link_poses, load_robot, robot_states
    from camplace.mobile.mounts import sensor_pose

    spec = parse_mobile_cell(TINY)
    model = load_robot(spec.mobile, spec.base_dir)
    q = np.radians([[0.0], [90.0]])
    poses = link_poses(model, q)["mast"]
    point, rot = np.array([0.06, 0.0, 0.4]), _looking((1.0, 0.0, 0.0))
    a, b = sensor_pose(poses[0], point, rot), sensor_pose(poses[1], point, rot)
    # The mast turns 90° about z at the arm's base (0, 0, 0.6 + 0.1): the sensor turns with it.
    np.testing.assert_allclose(a.position, [0.06, 0.0, 0.7 + 0.4], atol=1e-9)
    np.testing.assert_allclose(b.position, [0.0, 0.06, 0.7 + 0.4], atol=1e-9)
    np.testing.assert_allclose(a.forward, [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(b.forward, [0.0, 1.0, 0.0], atol=1e-9)
    # The platform is the robot frame itself, whatever the path.
    assert np.allclose(link_poses(model, q)["platform"], np.eye(4))
    st = robot_states(spec.mobile)
    assert len(st) == 1 and np.allclose(st.base, 0.0)


def _random_input(seed, v=14, h=9, cells=30):
    rng = np.random.default_rng(seed)
    hv = rng.random((v, h)) < 0.35
    bit_w = rng.uniform(0.5, 2.0, h)
    fa_sets = rng.random((v, cells)) < 0.3
    cell_w = rng.uniform(0.1, 1.0, cells)
    fa = fa_sets.astype(float) @ cell_w

    def union(rows):
        return float(cell_w[np.any(fa_sets[list(rows)], axis=0)].sum()) if rows else 0.0

    def fa_set(row):
        ids = np.flatnonzero(fa_sets[row])
        return ids, cell_w[ids]

    w_fa = 1.0
    w_hs = 10.0 * cell_w.sum() / bit_w.min()
    return (SearchInput(hv, bit_w, fa, union, w_hs, w_fa, norm=float(cells), fa_set=fa_set, fa_size=cells),
            fa_sets, cell_w)


def _brute(inp, n):
    best = None
    for combo in itertools.combinations(range(len(inp.hv)), n):
        cov = np.any(inp.hv[list(combo)], axis=0)
        cost = inp.cost(float(inp.bit_weight[~cov].sum()), inp.fa_union(list(combo)))
        best = cost if best is None else min(best, cost)
    return best


@pytest.mark.parametrize("seed", range(6))
def test_exhaustive_and_scalable_search_agree(seed):
    inp, _, _ = _random_input(seed)
    for n in (1, 2, 3):
        ref = _brute(inp, n)
        ex = exhaustive(inp, n)
        assert ex.cost == pytest.approx(ref, rel=1e-12) and ex.proven
        cover, complete = full_cover(inp, n)
        assert complete
        if cover is not None:
            assert cover.hs_cells == 0 and cover.proven
            assert cover.cost == pytest.approx(ref, rel=1e-12)      # a full cover is the lexicographic optimum
        else:
            assert ref > 0                                           # no n-set sees all: HS term remains
        if n == 2:
            pair, complete = pair_cover(inp)
            assert complete and (pair is None) == (cover is None)
            if pair is not None:
                assert pair.cost == pytest.approx(ref, rel=1e-12) and pair.proven
        bb = best_partial(inp, n)
        assert bb.proven and bb.cost == pytest.approx(ref, rel=1e-12)
    g = greedy(inp, 3)
    assert all(gs.cost >= _brute(inp, k + 1) - 1e-9 for k, gs in enumerate(g))


def test_plan_sensors_raises_the_count_until_full_visibility():
    inp, _, _ = _random_input(11, v=20, h=8)
    res = plan_sensors(inp, 5, exhaustive_limit=0)           # force the scalable search
    n = len(res.chosen.rows)
    assert res.full_visibility and res.chosen.hs_cells == 0 and res.chosen.proven
    assert res.stop == f"full human visibility with {n} sensor{'s' if n > 1 else ''}"
    assert res.chosen.cost == pytest.approx(_brute(inp, n), rel=1e-12)
    assert _brute(inp, n - 1) > 0                             # n − 1 sensors cannot see every cell


def test_a_hidden_human_gives_no_full_visibility():
    inp, _, _ = _random_input(5, v=12, h=6)
    hv = inp.hv.copy()
    hv[:, 2] = False                                          # a human cell no candidate sees
    inp = SearchInput(hv, inp.bit_weight, inp.fa, inp.fa_union, inp.w_hs, inp.w_fa, inp.norm)
    res = plan_sensors(inp, 4, exhaustive_limit=0)
    assert not res.full_visibility and res.chosen.hs_cells >= 1
    assert res.stop.startswith("no set reaches full visibility")


def test_a_wall_that_hides_the_human_gives_no_full_visibility(tmp_path):
    from camplace.mobile.pipeline import plan_mobile

    data = tomllib.loads(TINY.read_text())
    data["static"] = [{"name": "wall", "min": [0.9, -1.0, 0.0], "max": [1.0, 1.0, 1.0]}]   # hides the legs
    data["sensors"]["links"] = ["platform"]
    spec = parse_mobile_data(data, TINY)
    run = plan_mobile(spec)
    assert not run.result.full_visibility
    assert run.result.stop.startswith("no set reaches full visibility")
    row = run.summary["configurations"][0]
    assert row["HS"] > 0 and row["HV"] > 0


# ----------------------------------------------------------------------------- refusals
def _refusal(edit):
    data = tomllib.loads(TINY.read_text())
    edit(data)
    with pytest.raises(CellError) as err:
        spec = parse_mobile_data(data, TINY)
        from camplace.mobile.robot import load_robot
        from camplace.mobile.mounts import candidates

        candidates(load_robot(spec.mobile, spec.base_dir), spec.sensors.mount)
    message = str(err.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("edit, expected", [
    (lambda d: d["sensors"].update(fov=3), "sensors: unknown key(s) ['fov']"),
    (lambda d: d["danger"] if "danger" in d else d.update(danger={"gamma": 0.5}), "danger.gamma = 0.5: must be >= 1"),
    (lambda d: d["sensors"].update(d_min=7.0), "d_min = 7 must be below d_max = 6"),
    (lambda d: d.pop("human"), "human: missing; add it to the cell file"),
    (lambda d: d["sensors"].update(orientations_per_dof=0), "sensors.orientations_per_dof = 0: must be >= 1"),
    (lambda d: d["sensors"].update(links=[]), "sensors.links: missing or empty"),
    (lambda d: d["sensors"].update(links=["wheel"]), "sensors.links: ['wheel'] are not links with geometry"),
    (lambda d: d["mobile"]["waypoints"].append({"time": 0.0, "base": [1, 0, 0], "joints_deg": [0]}),
     "mobile.waypoints: times [0.0, 0.0] must strictly increase"),
    (lambda d: d["mobile"]["waypoints"][0].update(joints_deg=[400]),
     "mobile.waypoints[0] (#1): turn = 400.00° is outside its limits"),
    (lambda d: d["mobile"]["waypoints"][0].update(joints_deg=[0, 0]), "mobile.waypoints[0] (#1): 2 joint values"),
    (lambda d: d["human"]["waypoints"][0].update(position=[1.0, 2.0, 3.0]),
     "human.waypoints[0].position = [1.0, 2.0, 3.0]: must be a list of 2 finite numbers"),
    (lambda d: d["workspace"].update(cell_size=-1.0), "workspace.cell_size = -1.0: must be > 0"),
    (lambda d: d["sensors"].update(hfov_deg=180.0), "sensors.hfov_deg = 180: must be between 0 and 180"),
])
def test_bad_mobile_cells_are_refused_with_one_line(edit, expected):
    assert expected in _refusal(edit)


def test_too_small_w_hs_is_refused():
    with pytest.raises(CellError, match="too small for w_fa"):
        check_weights(1.0, 1.0, min_human_ksdf=2.0, max_total_ksdf=100.0)
    check_weights(51.0, 1.0, min_human_ksdf=2.0, max_total_ksdf=100.0)


# ----------------------------------------------------------------------------- command line
def test_cli_plan_and_evaluate_a_mobile_cell(tmp_path):
    out, cache = tmp_path / "out", ["--cache-dir", str(tmp_path / "cache")]
    run = subprocess.run([sys.executable, "-m", "camplace", "plan", str(TINY), "--out", str(out), "--quiet"] + cache,
                         check=False, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["format"] == "camplace.mobile-plan/1" and doc["full_visibility"] and not doc["scan_from_cache"]
    assert doc["stop_reason"].startswith("full human visibility with")
    assert len(doc["sensors"]) == doc["search"][-1]["sensors"]
    for s in doc["sensors"]:
        assert s["mount"]["link"] in ("platform", "mast") and len(s["mount"]["position"]) == 3
    row = doc["configurations"][0]
    assert row["HS"] == 0 and row["HV"] == row["H"] > 0 and row["FA"] > 0
    ev_out = tmp_path / "ev"
    ev = subprocess.run([sys.executable, "-m", "camplace", "evaluate", str(TINY), "--cameras", str(out / "plan.json"),
                         "--out", str(ev_out), "--quiet"], check=False, capture_output=True, text=True, timeout=300)
    assert ev.returncode == 0, ev.stderr
    evdoc = json.loads((ev_out / "evaluation.json").read_text())
    assert evdoc["configurations"] == doc["configurations"]
    assert evdoc["cost"] == pytest.approx(doc["cost"], rel=1e-9)
    # Deterministic: a second plan, its scan read from the cache, is the same document but for
    # the timings and that flag.
    again = tmp_path / "again"
    rerun = subprocess.run([sys.executable, "-m", "camplace", "plan", str(TINY), "--out", str(again), "--quiet"] + cache,
                           check=False, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    second = json.loads((again / "plan.json").read_text())
    assert second["scan_from_cache"] is True
    for d in (doc, second):
        d.pop("timings_s"), d.pop("peak_rss_mb"), d.pop("scan_from_cache")
    assert second == doc
    bad = subprocess.run([sys.executable, "-m", "camplace", "plan", str(TINY), "--out", str(tmp_path / "x"),
                          "--optimizer", "exact"], check=False, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--optimizer: does not apply" in bad.stderr


def test_danger_field_as_a_classification_function():
    from camplace.mobile.danger import classification_function
    from camplace.geometry.grid import Grid
    from camplace.importance import ClassificationInput, builtin_registry, register
    from camplace.geometry.occupancy import Occupancy

    grid = Grid.from_bounds((0.0, 0.0, 0.0), (1.0, 1.0, 0.2), 0.1)          # 10 x 10 x 2 voxels
    occupied = np.zeros((1,) + grid.shape, bool)
    occupied[0, 2, 3, 0] = True
    velocity = np.zeros((1,) + grid.shape + (3,), np.float32)
    velocity[0, 2, 3, 0] = (0.5, 0.0, 0.0)
    occ = Occupancy(occupied, velocity, np.zeros(grid.shape, bool))
    registry = register(builtin_registry(), classification_function())
    fn = registry["danger_field"]
    params = {"k1": 1.0, "k2": 2.0, "gamma": 1.0, "radius": 0.45}
    field = fn.compute(ClassificationInput(grid, np.zeros(1), occ), params)
    src = grid.centers()[2, 3, 0]
    p = DangerParams(k1=1.0, k2=2.0, gamma=1.0)
    # 0.3 m ahead along the velocity: 2·0.5·(1 + 1)/0.09 + 1/0.3 = 25.56
    assert field[0, 5, 3, 0] == pytest.approx(2 * 0.5 * 2 / 0.09 + 1 / 0.3, rel=1e-5)
    assert field[0, 2, 5, 1] == pytest.approx(danger_field(grid.centers()[2, 5, 1][None], src[None],
                                                           np.array([[0.5, 0.0, 0.0]]), p)[0], rel=1e-5)
    assert field[0, 2, 3, 0] == 0.0            # the hazard's own voxel
    assert field[0, 9, 9, 0] == 0.0            # beyond the radius
    assert fn.radius(params) == 0.45


def test_a_cancelled_plan_raises_and_writes_nothing(tmp_path):
    from camplace.errors import Cancelled
    from camplace.mobile.pipeline import plan_mobile

    stages = []

    def progress(stage, done, total):
        stages.append(stage)
        if stage == "human visibility" and done > 0:
            raise Cancelled("test")

    with pytest.raises(Cancelled):
        plan_mobile(parse_mobile_cell(TINY), progress=progress)
    assert stages[0] == "robot states" and "human visibility" in stages
