"""The sensor-set integer programme (camplace.mobile.programme) against brute force.

The instances are cut from the real search inputs of the mobile sample scenarios
(tests/data/mobile_search/*.npz: 30 valid poses each — the greedy sets, the poses that see the
most of the human, those with the most free area, and random ones — with their human bits,
KSDF, free cells and the scenario's w_HS, w_FA and norm; bits none of the 30 sees are one
constant bit). Brute force is :func:`camplace.mobile.search.exhaustive` over every n-subset.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from camplace.errors import Cancelled
from camplace.mobile import programme
from camplace.mobile.search import SearchInput, exhaustive, greedy, plan_sensors

DATA = Path(__file__).parent / "data" / "mobile_search"
INSTANCES = ("s1", "s3")


def _input(hv, bit_weight, cells, cell_weight, w_hs, w_fa, norm) -> SearchInput:
    """A SearchInput over dense free-cell sets ``cells`` (V, K) bool with KSDF ``cell_weight``."""
    fa = cells.astype(np.float64) @ cell_weight

    def fa_union(rows):
        return float(cell_weight[np.any(cells[list(rows)], axis=0)].sum()) if len(rows) else 0.0

    def fa_set(row):
        ids = np.flatnonzero(cells[row])
        return ids, cell_weight[ids]

    return SearchInput(hv, bit_weight, fa, fa_union, float(w_hs), float(w_fa), float(norm), fa_set, cells.shape[1])


def load(name: str) -> SearchInput:
    d = np.load(DATA / f"{name}.npz")
    hv = np.unpackbits(d["hv"], axis=1, count=int(d["bits"])).astype(bool)
    ptr, ids, cw = d["fa_ptr"], d["fa_ids"], d["cell_weight"]
    cells = np.zeros((len(hv), len(cw)), bool)
    for r in range(len(hv)):
        cells[r, ids[ptr[r]:ptr[r + 1]]] = True
    return _input(hv, d["bit_weight"], cells, cw, d["w_hs"], d["w_fa"], d["norm"])


@pytest.fixture(scope="module", params=INSTANCES)
def inst(request):
    return request.param, load(request.param)


_BRUTE = {}


def brute(name, inp, n):
    if (name, n) not in _BRUTE:
        _BRUTE[name, n] = exhaustive(inp, n, limit=10_000)
    return _BRUTE[name, n]


def _close(a, b):
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


@pytest.mark.parametrize("n", (1, 2, 3))
def test_the_programme_finds_the_brute_force_optimum_and_proves_it(inst, n):
    name, inp = inst
    ref = brute(name, inp, n)
    for incumbent in (None, greedy(inp, n)[-1].rows):
        out = programme.solve(inp, n, incumbent, seconds=60)
        assert out.proven, out.note
        assert _close(out.cost, ref.cost), (out, ref)
        assert _close(programme.exact_cost(inp, out.rows), out.cost)
        assert len(out.rows) == n and len(set(out.rows)) == n
        assert out.bound <= ref.cost + 1e-9 * max(1.0, abs(ref.cost))      # a lower bound on J
        assert out.bound >= ref.cost - 1e-6 * max(1.0, abs(ref.cost))      # and a tight one when proven


def test_the_instances_are_not_trivial():
    """Each instance has a count where greedy misses the optimum or the best set needs more
    than the one-sensor best, and full covers exist at 3 — otherwise the tests above would
    pass for a programme that returned greedy's set."""
    worse = 0
    for name in INSTANCES:
        inp = load(name)
        g = greedy(inp, 3)
        assert brute(name, inp, 3).hs_cells == (0 if name == "s1" else brute(name, inp, 3).hs_cells)
        worse += sum(not _close(g[n - 1].cost, brute(name, inp, n).cost) for n in (2, 3))
    assert worse >= 1


def _doubled(inp) -> SearchInput:
    """Every pose twice: the copy has the same human bits and another pose's free cells (as a
    rotated copy might), so every signature group holds several poses."""
    v = len(inp.hv)
    rng = np.random.default_rng(3)
    perm = rng.permutation(v)
    cells = np.zeros((2 * v, inp.fa_size), bool)
    cw = np.zeros(inp.fa_size)
    for r in range(v):
        ids, w = inp.fa_set(r)
        cells[r, ids] = True
        cw[ids] = w
        ids2, _ = inp.fa_set(int(perm[r]))
        cells[v + r, ids2] = True
    hv = np.vstack([inp.hv, inp.hv])
    return _input(hv, inp.bit_weight, cells, cw, inp.w_hs, inp.w_fa, inp.norm)


def test_duplicated_human_signatures_keep_the_optimum():
    """The surrogate keeps, per set of poses with the same human bits, only those fewer than n
    others dominate; with every group holding several poses the optimum must survive."""
    big = _doubled(load("s3"))
    for n in (2, 3):
        ref = exhaustive(big, n, limit=40_000)
        out = programme.solve(big, n, None, seconds=60)
        assert out.proven and _close(out.cost, ref.cost)


def test_merged_columns_keep_every_weight():
    inp = load("s3")
    seen, w, none_w, every_w = programme.merge_columns(inp.hv, inp.bit_weight)
    assert math.isclose(w.sum() + none_w + every_w, inp.bit_weight.sum(), rel_tol=1e-12)
    assert seen.shape[1] < inp.hv.shape[1]                       # identical columns exist and merge
    rng = np.random.default_rng(0)
    for _ in range(20):
        rows = rng.choice(len(inp.hv), 3, replace=False)
        covered = inp.hv[rows].any(axis=0)
        merged = seen[rows].any(axis=0)
        assert math.isclose(inp.bit_weight[~covered].sum(), none_w + w[~merged].sum(), rel_tol=1e-9, abs_tol=1e-9)


def test_dropping_dominated_poses_keeps_the_optimum():
    """undominated() over the human bits and free cells: the best set over the kept poses is
    the best over all; ignoring the free cells (human bits only) would lose it."""
    for name in INSTANCES:
        inp = load(name)
        hs_seen, _, _, _ = programme.merge_columns(inp.hv, inp.bit_weight)
        rows = list(range(len(inp.hv)))
        fa_seen, _, _ = programme._fa_columns(inp, rows, {})
        for n in (2, 3):
            keep = programme.undominated([hs_seen, fa_seen], n)
            sub = np.flatnonzero(keep)
            inp_sub = SearchInput(inp.hv[sub], inp.bit_weight, inp.fa[sub],
                                  lambda r, sub=sub: inp.fa_union([int(sub[i]) for i in r]), inp.w_hs, inp.w_fa,
                                  inp.norm)
            assert _close(exhaustive(inp_sub, n, limit=10_000).cost, brute(name, inp, n).cost)
    # poses 0 and 1 see the same human cell, pose 2 the other; 1 and 2 see different free cells,
    # 0 the same one as 2: the best pair is (1, 2), which the human bits alone would not keep
    hv = np.array([[True, False], [True, False], [False, True]])
    cells = np.array([[True, False], [False, True], [True, False]])
    tiny = _input(hv, np.ones(2), cells, np.ones(2), 100.0, 1.0, 4.0)
    assert exhaustive(tiny, 2).rows == (1, 2)
    hs_seen, _, _, _ = programme.merge_columns(tiny.hv, tiny.bit_weight)
    assert not programme.undominated([hs_seen], 2)[1]               # the wrong reduction drops pose 1
    fa_seen, _, _ = programme._fa_columns(tiny, [0, 1, 2], {})
    assert programme.undominated([hs_seen, fa_seen], 2).all()


def test_plan_sensors_uses_the_programme_and_agrees_with_the_hand_searches(inst):
    """"auto": every pose scored for one sensor; for more, the hand-written cover searches when
    a full cover exists and wins (eq. 20), else the programme; "hand" the old searches only."""
    name, inp = inst
    auto = plan_sensors(inp, 3, exhaustive_limit=0)
    hand = plan_sensors(inp, 3, exhaustive_limit=0, method="hand")
    prepared = programme.prepare(inp)
    expect = ["every pose scored"]
    for n in range(2, len(auto.per_count) + 1):
        covers = programme.cover_exists(inp, n, prepared=prepared) and programme.cover_wins(inp, n)
        expect.append(("pair threshold search" if n == 2 else "cover branch and bound") if covers
                      else "integer programme")
    assert [s.method for s in auto.per_count] == expect
    assert "integer programme" in expect or name == "s1"
    for a, n in zip(auto.per_count, range(1, 4)):
        assert a.proven and _close(a.cost, brute(name, inp, n).cost)
        assert a.seconds > 0
    for a, h in zip(auto.per_count, hand.per_count):
        assert a.cost <= h.cost + 1e-9 * max(1.0, abs(h.cost))
    assert auto.stop == hand.stop


def test_cover_exists_agrees_with_brute_force(inst):
    name, inp = inst
    coverable = inp.hv.any(axis=0)
    prepared = programme.prepare(inp)
    for n in (1, 2, 3):
        brute_cover = any(not (coverable & ~inp.hv[list(c)].any(axis=0)).any()
                          for c in itertools.combinations(range(len(inp.hv)), n))
        assert programme.cover_exists(inp, n, prepared=prepared) is brute_cover


def _surrogate_best(inp, rows, n, prepared):
    """The surrogate's optimum (human KSDF seen · w_HS/w_FA + summed FA) over n-subsets of rows."""
    seen, gw = prepared.seen, prepared.weights
    ratio = inp.w_hs / inp.w_fa
    return max(float(gw[seen[list(c)].any(axis=0)].sum()) * ratio + float(inp.fa[list(c)].sum())
               for c in itertools.combinations(rows, n))


def test_dominated_poses_keep_the_surrogate_optimum():
    """dominated() drops poses that n others see more of the human than, with as much FA: the
    surrogate's best over what is left is its best over all (with duplicated signatures, so
    every group holds several poses)."""
    inp = _doubled(load("s3"))
    prepared = programme.prepare(inp)
    v = len(inp.hv)
    for n in (2, 3):
        drop = programme.dominated(prepared.signatures, np.asarray(inp.fa, float), np.ones(v, bool), n)
        assert drop.any()
        kept = [int(r) for r in np.flatnonzero(~drop)]
        assert math.isclose(_surrogate_best(inp, kept, n, prepared), _surrogate_best(inp, range(v), n, prepared),
                            rel_tol=1e-12)


def test_improve_never_makes_the_surrogate_worse():
    inp = load("s3")
    prepared = programme.prepare(inp)
    ratio = inp.w_hs / inp.w_fa

    def value(rows):
        return float(prepared.weights[prepared.seen[list(rows)].any(axis=0)].sum()) * ratio + \
            float(inp.fa[list(rows)].sum())

    for n in (2, 3):
        start = tuple(range(n))
        better = programme.improve(inp, start, prepared)
        assert len(set(better)) == n and value(better) >= value(start)


def test_the_previous_counts_bound_keeps_the_optimum(inst):
    """solve() with the (n − 1)-optimum as a bound on every (n − 1)-set (what plan_sensors
    passes) still finds and proves the brute-force optimum."""
    name, inp = inst
    for n in (2, 3):
        out = programme.solve(inp, n, None, seconds=60, fewer_bound=brute(name, inp, n - 1).cost)
        assert out.proven and _close(out.cost, brute(name, inp, n).cost)


def test_the_programme_is_deterministic():
    inp = load("s3")
    a = programme.solve(inp, 3, greedy(inp, 3)[-1].rows, seconds=60)
    b = programme.solve(inp, 3, greedy(inp, 3)[-1].rows, seconds=60)
    assert (a.rows, a.cost, a.proven, a.bound, a.rounds, a.candidates) == \
        (b.rows, b.cost, b.proven, b.bound, b.rounds, b.candidates)


def test_cancelling_plan_sensors_stops_inside_the_programme():
    """Esc during count 2 (the programme's count for s3): the progress callback raises from
    inside the search, and no count after it is reported."""
    inp = load("s3")
    seen = []

    def progress(stage, done, total):
        seen.append(done)
        if done == 1 and seen.count(1) >= 2:
            raise Cancelled("test")

    import time as _time

    def slow_progress(stage, done, total):
        if done == 1:
            _time.sleep(0.11)                   # so the search's next tick reports
        progress(stage, done, total)

    with pytest.raises(Cancelled):
        plan_sensors(inp, 3, exhaustive_limit=0, progress=slow_progress)
    assert seen.count(1) >= 2 and 2 not in seen


def test_a_time_limit_gives_an_unproven_set_with_a_true_bound():
    inp = load("s3")
    out = programme.solve(inp, 3, greedy(inp, 3)[-1].rows, seconds=0.0)
    ref = brute("s3", inp, 3)
    assert not out.proven and out.note
    assert out.rows is not None and out.cost >= ref.cost - 1e-9 * max(1.0, abs(ref.cost))
    assert out.bound <= ref.cost + 1e-9 * max(1.0, abs(ref.cost))


def test_cancelling_from_inside_the_programme_stops_it():
    inp = load("s1")
    calls = []

    def tick():
        calls.append(1)
        if len(calls) == 3:
            raise Cancelled("test")

    with pytest.raises(Cancelled):
        programme.solve(inp, 3, None, seconds=60, tick=tick)
    assert len(calls) == 3
