"""The least-unseen-weight branch and bound (camplace.selection.branch) against brute force.

Random instances are drawn so that the optimum leaves little unseen, as on real cells (every
group is seen by a few rows, weights span three decades): that is where the must-cover
branching, the pair stage and the pair-table caps all act. Brute force scores every k-subset.
"""

import itertools

import numpy as np
import pytest

from camplace.selection.branch import least_unseen, pair_table, unseen_weight


def _instance(seed, n=14, g=120):
    rng = np.random.Generator(np.random.PCG64(seed))
    density = rng.uniform(0.15, 0.6)
    seen = rng.random((n, g)) < density
    # a few groups seen by one or two rows only, heavy ones among them: must-cover branching
    for col in rng.choice(g, size=g // 10, replace=False):
        seen[:, col] = False
        seen[rng.choice(n, size=int(rng.integers(1, 3)), replace=False), col] = True
    weights = np.exp(rng.uniform(0.0, np.log(1000.0), size=g))
    return seen, weights


def _brute(seen, weights, k):
    best = min(unseen_weight(seen, weights, rows) for rows in itertools.combinations(range(seen.shape[0]), k))
    return best


@pytest.mark.parametrize("seed", range(40))
def test_optimum_equals_brute_force(seed):
    seen, weights = _instance(seed)
    pairs = pair_table(seen, weights) if seed % 2 else None
    for k in (1, 2, 3, 4):
        truth = _brute(seen, weights, k)
        out = least_unseen(seen, weights, k, pairs=pairs, time_limit=60.0, best_first=seed % 4 >= 2)
        assert out.proven and out.stop == "optimal"
        assert len(out.rows) == k == len(set(out.rows))
        # the set it names leaves the weight it says, and that is the optimum
        assert out.unseen == pytest.approx(unseen_weight(seen, weights, out.rows), rel=1e-12)
        assert out.unseen == pytest.approx(truth, rel=1e-9, abs=1e-9)
        assert out.lower == pytest.approx(out.unseen, rel=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_stopped_search_gives_a_valid_lower_bound(seed):
    seen, weights = _instance(100 + seed, n=16, g=200)
    k = 4
    truth = _brute(seen, weights, k)
    for limit in (1, 3, 10):
        out = least_unseen(seen, weights, k, node_limit=limit, best_first=limit == 3)
        # the bound never passes the optimum and the incumbent is a real set no better than it
        assert out.lower <= truth * (1 + 1e-9) + 1e-12
        assert out.unseen >= truth * (1 - 1e-12)
        assert out.unseen == pytest.approx(unseen_weight(seen, weights, out.rows), rel=1e-12)
        if out.stop == "time_limit":
            assert not out.proven or out.unseen - out.lower <= 0


def test_start_set_and_tolerance():
    seen, weights = _instance(7)
    truth = _brute(seen, weights, 3)
    out = least_unseen(seen, weights, 3, start=(0, 1, 2))
    assert out.unseen == pytest.approx(truth, rel=1e-9)
    # with a tolerance the answer is within it and the bound says so
    loose = least_unseen(seen, weights, 3, start=(0, 1, 2), tolerance=0.05 * truth)
    assert loose.unseen <= truth + 0.05 * truth + 1e-9
    assert loose.lower <= truth + 1e-9


def test_pair_table_matches_definition():
    seen, weights = _instance(3, n=9, g=50)
    p = pair_table(seen, weights)
    for x in range(9):
        for y in range(9):
            want = weights[~seen[x] & ~seen[y]].sum()
            assert p[x, y] == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_everything_seen_and_degenerate_sizes():
    seen = np.zeros((5, 6), bool)
    seen[0, :3] = True
    seen[3, 3:] = True
    w = np.arange(1.0, 7.0)
    out = least_unseen(seen, w, 2)
    assert out.rows == (0, 3) and out.unseen == 0.0 and out.proven
    assert least_unseen(seen, w, 0).unseen == pytest.approx(w.sum())
    # k larger than the row count: every row
    assert least_unseen(seen, w, 9).rows == (0, 1, 2, 3, 4)


def test_tick_can_cancel():
    seen, weights = _instance(5, n=16, g=200)

    class Stop(Exception):
        pass

    calls = []

    def tick():
        calls.append(1)
        if len(calls) > 2:
            raise Stop

    with pytest.raises(Stop):
        least_unseen(seen, weights, 4, tick=tick)


def test_deterministic():
    seen, weights = _instance(11, n=16, g=200)
    a = least_unseen(seen, weights, 3)
    b = least_unseen(seen, weights, 3)
    assert a.rows == b.rows and a.unseen == b.unseen and a.nodes == b.nodes
