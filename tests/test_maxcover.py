"""The max-coverage algorithms (core/selection/maxcover.py) against brute force on small instances."""

import itertools
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from camplace.selection import maxcover as mc
from camplace.errors import CellError
from camplace.selection.matrix import CandidatePoses, CoverageMatrix

TOL = 1e-9
BOUND_TOL = 1e-6          # solver bounds carry a small slack


def matrix(seen, weights, total=None):
    seen = np.asarray(seen, bool)
    weights = np.asarray(weights, np.float64)
    n = seen.shape[0]
    cands = CandidatePoses(np.arange(n), tuple(range(n)), ("test",) * n)
    total = float(weights.sum()) if total is None else float(total)
    return CoverageMatrix(cands, seen, weights, total, np.arange(seen.shape[1]))


def random_matrix(seed, n=10, g=30, density=0.25, extra_total=0.0):
    rng = np.random.default_rng(seed)
    seen = rng.random((n, g)) < density
    weights = rng.random(g) + 0.05
    return matrix(seen, weights, weights.sum() + extra_total)


def brute(m, k, r=1):
    n = m.seen.shape[0]
    best = max(mc.redundant_coverage(m, s, r) for s in itertools.combinations(range(n), k))
    return best


SEEDS = range(8)


@pytest.mark.parametrize("seed", SEEDS)
def test_lazy_greedy_matches_greedy_small(seed):
    m = random_matrix(seed, extra_total=0.5)
    for k in (1, 3, 5):
        a, b = mc.greedy(m, k), mc.lazy_greedy(m, k)
        assert a.chosen == b.chosen
        assert a.coverage == pytest.approx(b.coverage, abs=1e-12)
        assert a.coverage == pytest.approx(m.coverage(a.chosen), abs=1e-12)


def test_lazy_greedy_fewer_evaluations_big():
    m = random_matrix(123, n=400, g=3000, density=0.02)
    a, b = mc.greedy(m, 15), mc.lazy_greedy(m, 15)
    assert a.chosen == b.chosen and len(a.chosen) == 15
    assert b.evaluations < a.evaluations / 3
    assert a.status == "greedy" and b.status == "lazy-greedy"


def test_greedy_ties_go_to_lowest_row():
    # rows 1 and 3 are identical and best; rows 0 and 2 identical and worse
    seen = [[1, 0, 0], [1, 1, 0], [1, 0, 0], [1, 1, 0]]
    m = matrix(seen, [1.0, 1.0, 1.0])
    for f in (mc.greedy, mc.lazy_greedy):
        s = f(m, 3)
        assert s.chosen == (1,)          # row 1, then nothing adds (group 2 is seen by none)
        assert s.coverage == pytest.approx(2 / 3)


def test_greedy_stops_at_target():
    m = random_matrix(3, n=12, g=40, density=0.3)
    full = mc.greedy(m, 12)
    t = full.coverage * 0.8
    for f in (mc.greedy, mc.lazy_greedy):
        s = f(m, 12, target=t)
        assert s.coverage >= t - 1e-12
        assert m.coverage(s.chosen[:-1]) < t


@pytest.mark.parametrize("seed", SEEDS)
def test_exact_equals_brute_force_and_ordering(seed):
    m = random_matrix(seed, n=11, g=35, density=0.2, extra_total=0.3)
    for k in (2, 3, 4):
        opt = brute(m, k)
        g = mc.greedy(m, k)
        ls = mc.local_search(m, g.chosen)
        e = mc.exact(m, k, time_limit=30)
        assert e.proven_optimal and e.status == "optimal"
        assert len(e.chosen) == k
        assert e.coverage == pytest.approx(opt, abs=TOL)
        assert m.coverage(e.chosen) == pytest.approx(e.coverage, abs=1e-12)
        assert e.coverage >= ls.coverage - TOL >= g.coverage - 2 * TOL
        assert ls.coverage == pytest.approx(m.coverage(ls.chosen), abs=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_anneal_at_least_start_and_deterministic(seed):
    m = random_matrix(seed, n=12, g=40, density=0.2)
    start = (0, 1, 2)
    a = mc.anneal(m, start, seed=seed, iterations=800)
    b = mc.anneal(m, start, seed=seed, iterations=800)
    assert a == b or (a.chosen == b.chosen and a.coverage == b.coverage)
    assert a.coverage >= m.coverage(start) - TOL
    assert a.coverage == pytest.approx(m.coverage(a.chosen), abs=1e-12)
    assert a.coverage <= brute(m, 3) + TOL
    assert len(set(a.chosen)) == 3


def test_local_search_deterministic_and_improves():
    m = random_matrix(5, n=12, g=40, density=0.2)
    start = (0, 1, 2)
    a, b = mc.local_search(m, start), mc.local_search(m, start)
    assert a.chosen == b.chosen
    assert a.coverage >= m.coverage(start)


@pytest.mark.parametrize("seed", SEEDS)
def test_bounds_are_upper_bounds(seed):
    m = random_matrix(seed, n=10, g=30, density=0.25, extra_total=0.2)
    for k in (1, 2, 3):
        opt = brute(m, k)
        g = mc.greedy(m, k)
        for sel in ((), g.chosen, g.chosen[:1], (0, 5)):
            sb = mc.submodular_bound(m, sel, k)
            assert sb >= opt - TOL
            assert sb >= m.coverage(sel) - TOL
            v, kind = mc.upper_bound(m, sel, k)
            assert kind in ("submodular", "lp", "branch and bound", mc.OPTIMUM)
            assert v >= opt - TOL and v <= sb + TOL
            if kind == mc.OPTIMUM:
                assert v == pytest.approx(opt, abs=TOL)
            # a search stopped at once still gives a bound
            v0, _ = mc.upper_bound(m, sel, k, use_lp=False, time_limit=0.0)
            assert opt - TOL <= v0 <= sb + TOL
        lp = mc.lp_bound(m, k)
        assert lp >= opt - TOL and lp <= 1.0
        assert g.upper_bound is not None and g.upper_bound >= opt - TOL
        lz = mc.lazy_greedy(m, k)
        assert lz.upper_bound is not None and lz.upper_bound >= opt - TOL


def test_greedy_suboptimal_exact_optimal():
    # universe of 6 unit groups: A = {0,1,2,3} (largest), B = {0,1,4}, C = {2,3,5}.
    # greedy takes A, then B or C (+1) -> 5/6; the best pair B + C covers all 6.
    seen = [[1, 1, 1, 1, 0, 0], [1, 1, 0, 0, 1, 0], [0, 0, 1, 1, 0, 1]]
    m = matrix(seen, np.ones(6))
    g = mc.greedy(m, 2)
    assert g.chosen == (0, 1) and g.coverage == pytest.approx(5 / 6)
    e = mc.exact(m, 2)
    assert set(e.chosen) == {1, 2} and e.coverage == pytest.approx(1.0) and e.proven_optimal
    ls = mc.local_search(m, g.chosen)
    assert set(ls.chosen) == {1, 2}
    assert mc.submodular_bound(m, (), 2) == 1.0                  # 4/6 + 3/6, clipped to 1
    assert mc.submodular_bound(m, g.chosen, 2) == 1.0            # 5/6 + 1/6 + 1/6, clipped


def test_redundancy_two_by_hand():
    # 4 unit groups; r=2 needs each group seen twice.
    # rows: 0 sees {0,1}, 1 sees {0,1,2}, 2 sees {2,3}, 3 sees {3}
    seen = [[1, 1, 0, 0], [1, 1, 1, 0], [0, 0, 1, 1], [0, 0, 0, 1]]
    m = matrix(seen, [1.0, 1.0, 1.0, 1.0])
    assert mc.redundant_coverage(m, (0, 1), 2) == pytest.approx(0.5)        # groups 0, 1
    assert mc.redundant_coverage(m, (0, 1, 2), 2) == pytest.approx(0.75)    # 0, 1, 2
    assert mc.redundant_coverage(m, (0, 1, 2, 3), 2) == pytest.approx(1.0)
    assert mc.redundant_coverage(m, (1,), 2) == 0.0
    e2 = mc.exact(m, 2, redundancy=2)
    assert set(e2.chosen) == {0, 1} and e2.coverage == pytest.approx(0.5) and e2.proven_optimal
    e3 = mc.exact(m, 3, redundancy=2)
    assert e3.coverage == pytest.approx(0.75)
    g = mc.greedy(m, 3, redundancy=2)
    assert g.coverage == pytest.approx(mc.redundant_coverage(m, g.chosen, 2))
    assert mc.lazy_greedy(m, 3, redundancy=2).chosen == g.chosen


@pytest.mark.parametrize("seed", range(5))
def test_exact_redundancy_two_equals_brute_force(seed):
    m = random_matrix(seed, n=9, g=25, density=0.4)
    for k in (2, 3, 4):
        e = mc.exact(m, k, redundancy=2, time_limit=30)
        assert e.proven_optimal
        assert e.coverage == pytest.approx(brute(m, k, r=2), abs=TOL)
        ls = mc.local_search(m, mc.greedy(m, k, redundancy=2).chosen, redundancy=2)
        assert ls.coverage <= e.coverage + TOL
        a = mc.anneal(m, ls.chosen, redundancy=2, iterations=300)
        assert ls.coverage - TOL <= a.coverage <= e.coverage + TOL


def test_single_failure_by_hand():
    # rows: 0 sees {0,1}, 1 sees {1,2}, 2 sees {3}; weights 1,2,3,4 (total 10)
    seen = [[1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 0, 1]]
    m = matrix(seen, [1.0, 2.0, 3.0, 4.0])
    # all three: 1.0. drop 0 -> lose group 0 (1) -> 0.9; drop 1 -> lose 2 (3) -> 0.7; drop 2 -> 0.6
    assert mc.single_failure_coverage(m, (0, 1, 2)) == pytest.approx(0.6)
    assert mc.single_failure_coverage(m, (0, 1)) == pytest.approx(0.3)     # drop 0 -> {1,2}=5; drop 1 -> {0,1}=3
    assert mc.single_failure_coverage(m, (2,)) == 0.0
    assert mc.single_failure_coverage(m, ()) == 0.0


def test_min_cameras_two_needed():
    # group weights 5, 5, 1 (total 11): one camera covers at most 5/11 < 0.9
    seen = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    m = matrix(seen, [5.0, 5.0, 1.0])
    count, sel, proof = mc.min_cameras(m, 0.9, 3)
    assert count == 2
    assert sel.coverage >= 0.9 and len(sel.chosen) == 2
    assert "1 cameras cannot" in proof
    count, sel, proof = mc.min_cameras(m, 0.4, 3)      # 5/11 > 0.4
    assert count == 1 and len(sel.chosen) == 1
    count, sel, proof = mc.min_cameras(m, 0.95, 1)
    assert count is None and "1 cameras cannot" in proof


def test_min_cameras_beats_greedy():
    # greedy needs 3 for full coverage (A, B, C); the optimum is 2 (B, C)
    seen = [[1, 1, 1, 1, 0, 0], [1, 1, 0, 0, 1, 0], [0, 0, 1, 1, 0, 1]]
    m = matrix(seen, np.ones(6))
    count, sel, proof = mc.min_cameras(m, 1.0, 3)
    assert count == 2 and set(sel.chosen) == {1, 2}
    assert "1 cameras cannot" in proof


def test_empty_and_degenerate():
    m = matrix(np.zeros((3, 0), bool), np.zeros(0), total=1.0)
    for f in (mc.greedy, mc.lazy_greedy, mc.exact):
        s = f(m, 2)
        assert s.coverage == 0.0
    m = random_matrix(1, n=5, g=10)
    assert mc.greedy(m, 0).chosen == ()
    assert mc.exact(m, 5).coverage == pytest.approx(m.coverage(range(5)))
    with pytest.raises(CellError):
        mc.greedy(m, 2, redundancy=0)


def test_imports_without_highspy():
    code = textwrap.dedent("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "highspy" or name.startswith("highspy."):
                    raise ImportError("blocked: " + name)
                return None
        sys.meta_path.insert(0, Block())
        import numpy as np
        import camplace, camplace.selection.matrix, camplace.selection.maxcover as mc
        from camplace.errors import CellError
        from camplace.selection.matrix import CandidatePoses, CoverageMatrix
        seen = np.eye(3, dtype=bool)
        m = CoverageMatrix(CandidatePoses(np.arange(3), (0, 1, 2), ("t",) * 3), seen,
                           np.ones(3), 3.0, np.arange(3))
        assert mc.greedy(m, 2).chosen == (0, 1)
        # one camera: every row scored; the branch and bound needs no solver
        assert mc.upper_bound(m, (), 1) == (1 / 3, mc.OPTIMUM)
        e = mc.exact(m, 2)
        assert e.proven_optimal and e.coverage == 2 / 3
        for call in (lambda: mc.exact(m, 2, redundancy=2), lambda: mc.lp_bound(m, 2)):
            try:
                call()
            except CellError as e:
                assert "needs highspy" in str(e), e
            else:
                raise SystemExit("no CellError")
        assert "highspy" not in sys.modules
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_programmes_that_would_not_fit_the_memory_limit_are_refused_or_skipped():
    m = random_matrix(5, n=10, g=30)
    need = mc.model_bytes(m)
    assert need == (int(m.seen.sum()) + 2 * 30 + 10) * mc.HIGHS_BYTES_PER_ENTRY
    with pytest.raises(CellError, match="max-coverage programme of 10 candidates x 30 importance groups"):
        mc.exact(m, 2, redundancy=2, memory_limit_bytes=need - 1)
    # the branch and bound (r = 1) checks its own estimate before it starts
    search = mc.engine_bytes(10, 30, 2)
    assert search == 3 * 300 + 8 * 100 + 16 * 300 + 2 * 10 * (90 + 30)
    with pytest.raises(CellError, match="exact search over 10 candidates x 30 importance groups for 2 cameras"):
        mc.exact(m, 2, memory_limit_bytes=search - 1)
    assert mc.exact(m, 2, memory_limit_bytes=search).coverage == pytest.approx(brute(m, 2), abs=TOL)
    # The bound falls back to the submodular one instead of failing; with room, the LP may win.
    value, kind = mc.upper_bound(m, [0], 2, memory_limit_bytes=min(need, search) - 1)
    assert kind == "submodular" and value == pytest.approx(mc.submodular_bound(m, [0], 2))
    # min cameras without room for the search: local search's count, said to be unproven
    count, sel, proof = mc.min_cameras(m, 0.99, 6, memory_limit_bytes=search - 1)
    assert sel.coverage >= 0.99 - 1e-9 or count is None
    assert "not proven" in proof and "exact search over 10 candidates" in proof


def test_candidate_matrix_is_refused_before_it_is_built():
    # one bit per pose and pair, packed, and as much again for the merge: 2 x 1e6 x 256 bytes
    assert mc.check_matrix_memory(2048, 1_000_000, None) == 512_000_000
    assert mc.check_matrix_memory(2048, 1_000_000, 512_000_000) == 512_000_000
    with pytest.raises(CellError, match="candidate matrix of 2048 poses x 1000000 importance pairs needs about 0.5 GB"):
        mc.check_matrix_memory(2048, 1_000_000, 511_999_999)


def test_exact_search_reports_progress_and_can_be_cancelled():
    from camplace.errors import Cancelled

    m = random_matrix(3, n=14, g=60, density=0.3)
    seen_stages = []

    def progress(stage, done, total):
        seen_stages.append(stage)
        raise Cancelled("stop")

    with pytest.raises(Cancelled):
        mc.exact(m, 3, progress=progress)
    assert seen_stages == ["exact search"]
    # without a callback the same search runs to the optimum
    assert mc.exact(m, 3).coverage == pytest.approx(brute(m, 3), abs=TOL)
