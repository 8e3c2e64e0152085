"""Known optima on real cells: the max-coverage optimizers (core/selection/maxcover.py) against
brute force over every subset of at most 3 of at most 40 candidate poses.

The instances are not random matrices: each is a real cell (tests/data/arm2_cell.toml, the
two-joint arm; sample_scenes/ur3_cell/cell_coarse.toml, the UR3 screwdriving cell) prepared
through the public pipeline, its pruned candidate matrix built as the matrix optimizers build it
(pruned_candidates + coverage_matrix), and then restricted to 40 of its rows (the best-scoring
ones, or a seeded choice) with the columns merged again (merge_columns) and the total left
unchanged, so every coverage stays a fraction of the cell's whole importance.

The reference is independent of CoverageMatrix: the restricted poses are scored pair by pair
with ``prepared.seen``, each support pair becomes a 64-bit mask of the rows that see it, and
every subset's coverage is the weight of the pairs whose mask meets the subset's mask.
"""

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from camplace.cell.cellfile import load_cell
from camplace.selection import maxcover as mc
from camplace.selection.bounds import matrix_details
from camplace.selection.evaluation import pair_weights
from camplace.selection.matrix import CandidatePoses, CoverageMatrix, coverage_matrix, merge_columns
from camplace.selection.pruning import pruned_candidates
from camplace.stages import importance_for, prepare

ROOT = Path(__file__).resolve().parent.parent
CELLS = {"arm2": ROOT / "tests" / "data" / "arm2_cell.toml",
         "ur3": ROOT / "sample_scenes" / "ur3_cell" / "cell_coarse.toml"}
FULL_ROWS = 200           # rows of the pruned matrix the instances are cut from (built in < 1 s)
SUB_ROWS = 40             # 40 choose 3 = 9,880 subsets: brute force in well under a second
K_MAX = 3
EXACT = 1e-12             # exact optimum against brute force: both sum the same weights
BOUND_TOL = 1e-9          # a bound may sit this far below the optimum (float sums)
SLACK = 1e-6              # how far above the optimum a solver's bound may sit (LP tolerance 1e-7)
REACH = 1e-12             # coverage >= target - REACH counts as reaching it (as in maxcover)

# The one real-cell instance where lazy greedy and local search both miss the optimum: arm2,
# seeded rows with seed 0, 2 cameras (optimum 0.997513, lazy greedy 0.995821, local search
# 0.995860 when found). Found by `python scripts/find_suboptimal_instance.py`, which walks the
# instances in a fixed order (each cell's best rows, then seeds 0, 1, ...; k = 2, 3) and stops
# at the first where both are below brute force.
SUBOPTIMAL = ("arm2", "seed", 0, 2)


@dataclass(frozen=True)
class Cell:
    prepared: object
    weights: np.ndarray           # (S,) importance of every support pair
    matrix: CoverageMatrix        # the pruned candidate matrix, FULL_ROWS rows


@dataclass(frozen=True)
class Instance:
    name: str
    cell: str                     # key of CELLS
    rows: np.ndarray              # rows of the cell's matrix, ascending
    sub: CoverageMatrix           # the matrix restricted to them
    brute: tuple                  # brute[k]: best coverage of k rows, k = 0..K_MAX
    fewest: object                # fewest(target, k_max): the fewest rows (<= k_max) reaching it, or None
    solved: dict                  # k -> mc.exact(sub, k), solved once per instance (HiGHS takes seconds)

    def exact(self, k):
        if k not in self.solved:
            self.solved[k] = mc.exact(self.sub, k, time_limit=60)
        return self.solved[k]


_cells: dict = {}


def real_cell(name) -> Cell:
    """The prepared cell and its pruned matrix, built once per test session."""
    if name not in _cells:
        cell = load_cell(CELLS[name], {"threads": 2})
        prepared = prepare(cell)
        weights = pair_weights(prepared.support, importance_for(prepared))
        cands = pruned_candidates(prepared, weights, max_rows=FULL_ROWS)
        _cells[name] = Cell(prepared, weights, coverage_matrix(prepared, weights, cands))
    return _cells[name]


def choose_rows(m, how, seed=0, n=SUB_ROWS) -> np.ndarray:
    """``n`` rows of ``m``: the best single-camera coverages (ties: lowest row), or a seeded choice."""
    if how == "best":
        single = m.seen.astype(np.float64) @ m.weights
        return np.sort(np.argsort(-single, kind="stable")[:n])
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(m.seen.shape[0], size=n, replace=False))


def restrict(m, rows) -> CoverageMatrix:
    """``m`` with only ``rows``: columns merged again, total unchanged."""
    rows = np.asarray(rows)
    seen, weights, group_of_col = merge_columns(m.seen[rows], m.weights)
    group_of_pair = np.where(m.group_of_pair >= 0, group_of_col[np.maximum(m.group_of_pair, 0)], -1)
    c = m.candidates
    cands = CandidatePoses(c.position_index[rows], tuple(c.poses[i] for i in rows), tuple(c.labels[i] for i in rows))
    return CoverageMatrix(cands, seen, weights, m.total, group_of_pair)


def pair_masks(cell, m, rows) -> tuple:
    """(masks (U,) uint64, weights (U,)): the distinct sets of ``rows`` that see a weighted pair,
    bit i = ``rows[i]`` sees it, from ``prepared.seen`` (pair level, no CoverageMatrix), with the
    summed importance of the pairs of each set."""
    assert len(rows) <= 64
    poses = [m.candidates.poses[i] for i in rows]
    seen = cell.prepared.seen(poses, rows=[int(m.candidates.position_index[i]) for i in rows])   # (P, S)
    bits = np.left_shift(np.uint64(1), np.arange(len(rows), dtype=np.uint64))
    masks = np.bitwise_or.reduce(np.where(seen, bits[:, None], np.uint64(0)), axis=0)
    live = (masks != 0) & (cell.weights > 0)
    uniq, inverse = np.unique(masks[live], return_inverse=True)
    return uniq, np.bincount(inverse.reshape(-1), weights=cell.weights[live], minlength=len(uniq))


def brute_force(masks, weights, total, n, k) -> tuple:
    """(best coverage, the lowest best subset) over every k of n rows."""
    if k == 0:
        return 0.0, ()
    combos = np.array(list(itertools.combinations(range(n), k)), np.uint64)
    sel = np.bitwise_or.reduce(np.left_shift(np.uint64(1), combos), axis=1)
    values = np.empty(len(sel))
    for a in range(0, len(sel), 2048):
        values[a:a + 2048] = ((sel[a:a + 2048, None] & masks[None, :]) != 0) @ weights / total
    best = int(np.argmax(values))
    return float(values[best]), tuple(int(i) for i in combos[best])


def brute_coverage(masks, weights, total, subset) -> float:
    sel = np.uint64(0)
    for i in subset:
        sel |= np.uint64(1) << np.uint64(i)
    return float(weights[(masks & sel) != 0].sum()) / total


def instance(cell_name, how, seed=0) -> Instance:
    cell = real_cell(cell_name)
    m = cell.matrix
    rows = choose_rows(m, how, seed)
    masks, weights = pair_masks(cell, m, rows)
    total = float(cell.weights.sum())
    brute = tuple(brute_force(masks, weights, total, len(rows), k)[0] for k in range(K_MAX + 1))

    def fewest(target, k_max=K_MAX):
        return next((k for k in range(k_max + 1) if brute[k] >= target - REACH), None)

    return Instance(f"{cell_name}-{how}{seed if how == 'seed' else ''}", cell_name, rows, restrict(m, rows), brute, fewest, {})


# The best-scoring rows (similar poses: 3 cameras stay below full coverage) and one seeded
# choice per cell (varied poses); arm2 seed 3 is the first arm2 seed whose 3-camera optimum is
# below 1, ur3 seed 1 one where 2 cameras nearly reach 1.
INSTANCES = [("arm2", "best", 0), ("arm2", "seed", 3), ("ur3", "best", 0), ("ur3", "seed", 1)]


@pytest.fixture(scope="module", params=INSTANCES, ids=lambda p: f"{p[0]}-{p[1]}{p[2] if p[1] == 'seed' else ''}")
def inst(request):
    return instance(*request.param)


def test_instance_is_not_trivial(inst):
    # brute force must have something to find: a real gain from each extra camera, and no
    # single camera already sees everything
    b = inst.brute
    assert inst.sub.seen.shape[0] == SUB_ROWS
    assert 0.0 < b[1] < b[2] <= b[3] <= 1.0


def test_restricted_matrix_scores_like_the_pairs(inst):
    # the merged restriction must give every subset the coverage the pair-level reference gives
    cell = real_cell(inst.cell)
    masks, weights = pair_masks(cell, cell.matrix, inst.rows)
    total = float(cell.weights.sum())
    assert inst.sub.total == total
    rng = np.random.default_rng(5)
    for _ in range(20):
        subset = tuple(int(i) for i in rng.choice(SUB_ROWS, size=int(rng.integers(1, 4)), replace=False))
        assert inst.sub.coverage(subset) == pytest.approx(brute_coverage(masks, weights, total, subset), abs=EXACT)


@pytest.mark.parametrize("k", range(1, K_MAX + 1))
def test_exact_is_the_brute_force_optimum(inst, k):
    e = inst.exact(k)
    assert e.proven_optimal, e.status
    assert len(e.chosen) == k
    assert abs(e.coverage - inst.brute[k]) <= EXACT, (e.coverage, inst.brute[k])
    assert abs(inst.sub.coverage(e.chosen) - e.coverage) <= EXACT
    assert e.upper_bound is not None and e.upper_bound >= inst.brute[k] - BOUND_TOL


@pytest.mark.parametrize("k", range(1, K_MAX + 1))
def test_bounds_are_at_least_the_optimum(inst, k):
    m = inst.sub
    lazy = mc.lazy_greedy(m, k)
    e = inst.exact(k)
    for start in (lazy.chosen, e.chosen):
        value, kind = mc.upper_bound(m, list(start), k)
        assert inst.brute[k] - BOUND_TOL <= value <= 1.0, (kind, value, inst.brute[k])
        plan_bound = matrix_details(m, list(start), k, "test")["upper_bound"]["value"]
        assert inst.brute[k] - BOUND_TOL <= plan_bound <= 1.0, (plan_bound, inst.brute[k])
    assert lazy.upper_bound is not None and lazy.upper_bound >= inst.brute[k] - BOUND_TOL
    assert mc.submodular_bound(m, list(lazy.chosen), k) >= inst.brute[k] - BOUND_TOL
    assert mc.lp_bound(m, k) >= inst.brute[k] - BOUND_TOL


def test_one_camera_bound_is_the_optimum(inst):
    # for one camera the best single pose is known exhaustively: a bound above it proves nothing
    m = inst.sub
    best = inst.exact(1)
    value, kind = mc.upper_bound(m, list(best.chosen), 1)
    assert abs(value - inst.brute[1]) <= SLACK, (kind, value, inst.brute[1])
    plan_bound = matrix_details(m, list(best.chosen), 1, "test")["upper_bound"]["value"]
    assert abs(plan_bound - inst.brute[1]) <= SLACK, (plan_bound, inst.brute[1])


def targets(brute):
    """Targets with a known fewest count: each optimum itself, half-way between optima, just
    above one optimum, and half-way from the 3-camera optimum to 1 (when there is room)."""
    out = []
    for k in range(1, K_MAX + 1):
        out += [brute[k], (brute[k - 1] + brute[k]) / 2, brute[k - 1] + 1e-9]
    if brute[K_MAX] < 1.0 - 1e-9:
        out.append((brute[K_MAX] + 1.0) / 2)
    return sorted({t for t in out if REACH < t <= 1.0})


@pytest.mark.parametrize("k_max", range(1, K_MAX + 1))
def test_min_cameras_is_the_brute_force_fewest(inst, k_max):
    # every target at every camera limit, so each instance also has targets no k_max cameras
    # reach (count None); all mismatches are collected, then reported together
    m = inst.sub
    wrong = []
    assert any(inst.fewest(t, k_max) is None for t in targets(inst.brute)) or inst.brute[k_max] >= 1.0 - 1e-9
    for target in targets(inst.brute):
        want = inst.fewest(target, k_max)
        count, sel, proof = mc.min_cameras(m, target, k_max, time_limit=60)
        if count != want:
            wrong.append(f"target {target:.12f}, k_max {k_max}: min_cameras {count} ({proof}); brute force {want}")
            continue
        if count is None:
            assert len(sel.chosen) <= k_max
            assert sel.coverage < target - REACH
        else:
            assert len(sel.chosen) == count
            assert sel.coverage >= target - REACH
            assert abs(m.coverage(sel.chosen) - sel.coverage) <= EXACT
    assert not wrong, "\n".join(wrong)


def test_coverage_within_one_and_monotone_in_k(inst):
    m = inst.sub
    results = {"exact": [], "lazy-greedy": [], "local-search": [], "bound": []}
    for k in range(1, K_MAX + 1):
        e = inst.exact(k)
        lazy = mc.lazy_greedy(m, k)
        ls = mc.local_search(m, lazy.chosen)
        bound, _ = mc.upper_bound(m, list(e.chosen), k)
        results["exact"].append(e.coverage)
        results["lazy-greedy"].append(lazy.coverage)
        results["local-search"].append(ls.coverage)
        results["bound"].append(bound)
        assert lazy.coverage - EXACT <= ls.coverage <= e.coverage + EXACT
        assert e.coverage <= bound + BOUND_TOL
    for name, values in results.items():
        assert all(0.0 <= v <= 1.0 for v in values), (name, values)
    # more cameras never see less: the optimum, and greedy (its picks for k are a prefix of
    # k + 1's). Local search is not asserted: a swap optimum for k + 1 may lie below one for k.
    for name in ("exact", "lazy-greedy"):
        v = results[name]
        assert all(a <= b + EXACT for a, b in zip(v, v[1:])), (name, v)
    assert results["exact"] == pytest.approx(list(inst.brute[1:]), abs=EXACT)


def test_an_instance_where_greedy_and_local_search_miss_the_optimum():
    cell_name, how, seed, k = SUBOPTIMAL
    inst = instance(cell_name, how, seed)
    lazy = mc.lazy_greedy(inst.sub, k)
    ls = mc.local_search(inst.sub, lazy.chosen)
    e = inst.exact(k)
    best = inst.brute[k]
    assert abs(e.coverage - best) <= EXACT and e.proven_optimal
    # strictly below the optimum by more than rounding: if this fails the instance has stopped
    # being one (a change in pruning or visibility); find another with the script named above
    assert lazy.coverage < best - 1e-9, (lazy.coverage, best)
    assert ls.coverage < best - 1e-9, (ls.coverage, best)


@pytest.mark.parametrize("k", range(1, K_MAX + 1))
def test_pose_set_bound_is_at_least_the_brute_force_optimum(inst, k):
    # the bound a plan without a candidate matrix gets (paper-greedy's): over the 40 poses of
    # the instance given as orientation sets (one pose per set, at its position), from the
    # lazy-greedy cameras; for one camera it is the best pose's coverage itself
    from camplace.selection.base import PlannedCamera
    from camplace.selection.bounds import pose_set_bound

    cell = real_cell(inst.cell)
    m = cell.matrix
    n_pos = len(cell.prepared.candidates)
    sets = []
    for r in inst.rows:
        s = [None] * n_pos
        s[int(m.candidates.position_index[r])] = m.candidates.poses[r]
        sets.append(s)
    lazy = mc.lazy_greedy(inst.sub, k)
    cams = [PlannedCamera(f"c{i}", m.candidates.poses[inst.rows[j]], 0.0, 0.0, int(m.candidates.position_index[inst.rows[j]]))
            for i, j in enumerate(lazy.chosen)]
    value, kind, proven = pose_set_bound(cell.prepared, cell.weights, cams, [sets], time_limit=30.0)
    assert value >= inst.brute[k] - BOUND_TOL, (value, inst.brute[k], kind)
    assert value <= 1.0
    if k == 1:
        assert proven and value == pytest.approx(inst.brute[1], rel=2e-6)
    if proven:
        assert value == pytest.approx(inst.brute[k], rel=2e-6, abs=1e-9), kind
