"""Weighted maximum coverage over a :class:`~camplace.selection.matrix.CoverageMatrix`.

The algorithms the optimizers share: plain greedy, lazy greedy (CELF), best-improvement
swap local search, simulated annealing over swaps, the exact integer programme (HiGHS),
the Nemhauser–Wolsey data-dependent bound and the LP relaxation bound, the fewest cameras
reaching a target (with a proof), and redundancy / single-failure coverage.

Objective. With redundancy ``r`` the objective is the importance seen by at least ``r``
chosen candidates, as a fraction of ``m.total``. For ``r = 1`` that is the plain coverage,
monotone submodular. For ``r >= 2`` it is not submodular (a single camera adds nothing), so
greedy and lazy greedy then maximise the submodular surrogate ``sum_g w_g min(c_g, r) / r``
(``c_g`` = chosen candidates seeing group g), which equals the objective for ``r = 1``; the
coverage they report is always the true r-objective.

Exact ties. Greedy and CELF compare gains computed with the weights rounded up to integers
whose sum stays below 2**51, so every partial sum is exact in float64 and a gain does not
depend on the order of summation (matrix-vector product in greedy, one row in CELF): both
then pick the same rows, ties to the lowest row. Reported coverages use the real weights.

Memory. ``m.seen`` is bool (N, G); nothing here makes a dense N×G float matrix — products are
taken in row chunks and the integer programme's matrix is built column-wise (CSC) from the
rows of ``m.seen``.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import CellError
from ..highs import new_highs
from .branch import least_unseen, padded_rows, pair_table
from .reduction import mapped_rows, reduce

_MISSING_HIGHS = "the exact optimizer needs highspy (pip install highspy); choose another optimizer"
_CHUNK_ELEMENTS = 1 << 23          # ~64 MB of float64 per chunk of rows in the products
_REACH = 1e-12                     # coverage >= target - _REACH counts as reaching it
_BOUND_SLACK = 1e-7                # solver bounds are trusted to this tolerance
_PRESOLVE_MAX_NNZ = 2_000_000      # larger integer programmes are solved without HiGHS presolve
#: Peak bytes HiGHS needs per matrix entry of the max-coverage programme (measured: 3.7 GB for
#: N = 2,000 x G = 50,000 at density 0.3, i.e. 30 M entries, ~123 B each; rounded up).
HIGHS_BYTES_PER_ENTRY = 150


def model_bytes(m) -> int:
    """Estimated peak bytes of the max-coverage programme of ``m`` in HiGHS (from its entry count)."""
    return int((int(m.seen.sum()) + 2 * m.seen.shape[1] + m.seen.shape[0]) * HIGHS_BYTES_PER_ENTRY)


@dataclass(frozen=True)
class Selection:
    """A chosen set of candidate rows and what is known about it."""

    chosen: tuple
    coverage: float
    status: str
    proven_optimal: bool = False
    upper_bound: float | None = None
    evaluations: int = 0
    seconds: float = 0.0
    #: What the exact search did (reduction sizes, nodes, stop), for plan.json; None otherwise.
    report: dict | None = None


# ----------------------------------------------------------------------------- helpers

def _quantised(m) -> np.ndarray:
    """Weights as integers in float64 (ceil, so positive stays positive), total < 2**51."""
    w = np.asarray(m.weights, np.float64)
    if len(w) == 0:
        return w.copy()
    s = float(w.sum())
    if s <= 0:
        return np.zeros_like(w)
    scale = float(2 ** 50) / s
    return np.ceil(w * scale)


def _matvec(seen: np.ndarray, vec: np.ndarray, rows=None) -> np.ndarray:
    """``seen[rows] @ vec`` in float64 without a dense float copy of the whole matrix;
    columns where ``vec`` is zero are skipped when that pays."""
    if rows is not None:
        seen = seen[rows] if len(rows) else seen[:0]
    n, g = seen.shape
    out = np.zeros(n, np.float64)
    if n == 0 or g == 0:
        return out
    live = np.flatnonzero(vec)
    if len(live) == 0:
        return out
    cols = None
    if len(live) < 0.6 * g:
        cols = live
        vec = vec[live]
        g = len(live)
    step = max(1, _CHUNK_ELEMENTS // max(g, 1))
    for a in range(0, n, step):
        block = seen[a:a + step]
        if cols is not None:
            block = block[:, cols]
        out[a:a + step] = block.astype(np.float64) @ vec
    return out


def _rows(selection) -> list:
    return [int(i) for i in selection]


def _counts(m, selection) -> np.ndarray:
    sel = _rows(selection)
    if not sel:
        return np.zeros(m.seen.shape[1], np.int64)
    return m.seen[sel].sum(axis=0, dtype=np.int64)


def _value(m, counts, r) -> float:
    if m.total <= 0:
        return 0.0
    return float(m.weights[counts >= r].sum()) / m.total


def _check_redundancy(redundancy) -> int:
    r = int(redundancy)
    if r < 1:
        raise CellError(f"redundancy must be at least 1 (got {redundancy})")
    return r


def redundant_coverage(m, selection, r) -> float:
    """Importance seen by at least ``r`` of the selected candidates, as a fraction of the total."""
    r = _check_redundancy(r)
    return _value(m, _counts(m, selection), r)


def single_failure_coverage(m, selection) -> float:
    """Worst coverage left when any one selected camera drops out (one or no camera: 0.0)."""
    sel = _rows(selection)
    if len(sel) <= 1:
        return 0.0
    counts = _counts(m, sel)
    full = _value(m, counts, 1)
    worst = full
    for i in sel:
        lost = m.seen[i] & (counts == 1)
        worst = min(worst, full - float(m.weights[lost].sum()) / m.total)
    return max(0.0, worst)


# ----------------------------------------------------------------------------- greedy

def _greedy_bound(bounds) -> float | None:
    return min(bounds) if bounds else None


def greedy(m, k, target=1.0, redundancy=1) -> Selection:
    """Plain greedy: each round adds the row with the largest gain (ties: lowest row) until
    ``k`` rows, the ``target`` coverage, or no row adds anything."""
    t0 = time.perf_counter()
    r = _check_redundancy(redundancy)
    n, g = m.seen.shape
    k = max(0, min(int(k), n))
    q = _quantised(m)
    counts = np.zeros(g, np.int64)
    chosen: list = []
    taken = np.zeros(n, bool)
    evaluations = 0
    prefix = []             # (f(S_j) real, sorted-desc real gains of S_j) for the r = 1 bound
    value = 0.0
    while len(chosen) < k and value < target - _REACH:
        remaining = np.where(counts < r, q, 0.0)
        gains = _matvec(m.seen, remaining)
        evaluations += n - len(chosen)
        gains[taken] = -1.0
        best = int(np.argmax(gains))
        if gains[best] <= 0:
            break
        if r == 1:
            prefix.append((value, gains))
        chosen.append(best)
        taken[best] = True
        counts += m.seen[best]
        value = _value(m, counts, r)
    ub = _prefix_bound(m, prefix, len(chosen), value) if r == 1 else None
    return Selection(tuple(chosen), value, "greedy", upper_bound=ub, evaluations=evaluations,
                     seconds=time.perf_counter() - t0)


def _prefix_bound(m, prefix, k, final) -> float | None:
    """min over greedy prefixes S_j of f(S_j) + sum of the k largest gains w.r.t. S_j; the
    gains are in quantised units (rounded up, so the bound stays valid after rescaling).
    A selection that covers everything is its own bound."""
    if final >= 1.0 - _REACH:
        return 1.0
    if not prefix or k == 0:
        return None
    # quantised gains >= real gains * 2**50 / sum(w) (weights rounded up), so this stays valid
    unit = float(m.weights.sum()) / m.total / float(2 ** 50) if m.total > 0 else 0.0
    best = 1.0
    for value, gains in prefix:
        top = np.sort(np.maximum(gains, 0.0))[::-1][:k]
        best = min(best, value + float(top.sum()) * unit * (1 + 1e-12) + 1e-12)
    return max(min(1.0, best), final)


def lazy_greedy(m, k, target=1.0, redundancy=1) -> Selection:
    """Lazy greedy (CELF): the same rows as :func:`greedy`, re-evaluating only the row on top
    of a max-heap of stale gains (which stay upper bounds by submodularity)."""
    t0 = time.perf_counter()
    r = _check_redundancy(redundancy)
    n, g = m.seen.shape
    k = max(0, min(int(k), n))
    q = _quantised(m)
    counts = np.zeros(g, np.int64)
    chosen: list = []
    value = 0.0
    evaluations = 0
    if k == 0 or value >= target - _REACH:
        return Selection((), 0.0, "lazy-greedy", seconds=time.perf_counter() - t0)
    gains = _matvec(m.seen, q)
    evaluations += n
    heap = [(-float(gains[i]), i, 0) for i in range(n)]
    heapq.heapify(heap)
    stale = np.asarray(gains, np.float64).copy()        # current heap value of each row
    bounds = []
    rnd = 0
    while len(chosen) < k and value < target - _REACH and heap:
        neg, row, when = heap[0]
        if when == rnd:
            if -neg <= 0:
                break
            heapq.heappop(heap)
            if r == 1:
                bounds.append((value, stale.copy()))   # stale values bound the current gains
            chosen.append(row)
            stale[row] = 0.0
            counts += m.seen[row]
            value = _value(m, counts, r)
            rnd += 1
            continue
        mask = m.seen[row] & (counts < r)
        gain = float(q[mask].sum())
        evaluations += 1
        stale[row] = gain
        heapq.heapreplace(heap, (-gain, row, rnd))
    ub = None
    if r == 1:
        ub = _prefix_bound(m, bounds, len(chosen), value)
    return Selection(tuple(chosen), value, "lazy-greedy", upper_bound=ub, evaluations=evaluations,
                     seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- swaps

def local_search(m, start, redundancy=1, max_rounds=200) -> Selection:
    """Best-improvement swaps: each round replaces the one chosen row by the one other row that
    raises the objective most (ties: first chosen position, then lowest row), while it rises."""
    t0 = time.perf_counter()
    r = _check_redundancy(redundancy)
    n, g = m.seen.shape
    sel = list(dict.fromkeys(_rows(start)))
    q = _quantised(m)
    counts = _counts(m, sel)
    evaluations = 0
    rounds = 0
    status = "local-search"
    while sel and len(sel) < n and rounds < max_rounds:
        rounds += 1
        taken = np.zeros(n, bool)
        taken[sel] = True
        best = (0.0, -1, -1)
        for pos, i in enumerate(sel):
            after = counts - m.seen[i]
            loss = float(q[m.seen[i] & (counts >= r) & (after < r)].sum())
            gains = _matvec(m.seen, np.where(after == r - 1, q, 0.0))
            evaluations += n - len(sel)
            gains[taken] = -np.inf
            j = int(np.argmax(gains))
            delta = float(gains[j]) - loss
            if delta > best[0]:
                best = (delta, pos, j)
        if best[1] < 0:
            break
        _, pos, j = best
        counts += m.seen[j].astype(np.int64) - m.seen[sel[pos]]
        sel[pos] = j
    else:
        if rounds >= max_rounds:
            status = "local-search (round limit)"
    value = _value(m, counts, r)
    return Selection(tuple(sel), value, status, evaluations=evaluations,
                     seconds=time.perf_counter() - t0)


def anneal(m, start, seed=0, iterations=5000, redundancy=1) -> Selection:
    """Simulated annealing over swaps (one chosen row for one other), geometric cooling from
    1 % to 0.001 % coverage; returns the best selection seen. Deterministic per ``seed``."""
    t0 = time.perf_counter()
    r = _check_redundancy(redundancy)
    n, g = m.seen.shape
    sel = list(dict.fromkeys(_rows(start)))
    counts = _counts(m, sel)
    value = _value(m, counts, r)
    best_sel, best_value = list(sel), value
    k = len(sel)
    evaluations = 0
    if k == 0 or k >= n or iterations <= 0 or m.total <= 0:
        return Selection(tuple(sel), value, "anneal", seconds=time.perf_counter() - t0)
    rng = np.random.Generator(np.random.PCG64(seed))
    w = np.asarray(m.weights, np.float64) / m.total
    in_sel = np.zeros(n, bool)
    in_sel[sel] = True
    t_hi, t_lo = 1e-2, 1e-5
    for it in range(int(iterations)):
        temp = t_hi * (t_lo / t_hi) ** (it / max(1, iterations - 1))
        pos = int(rng.integers(k))
        j = int(rng.integers(n - k))
        # the j-th row not selected
        j = int(np.flatnonzero(~in_sel)[j])
        i = sel[pos]
        si, sj = m.seen[i], m.seen[j]
        only_i = si & ~sj
        only_j = sj & ~si
        delta = float(w[only_j & (counts == r - 1)].sum()) - float(w[only_i & (counts == r)].sum())
        evaluations += 1
        if delta >= 0 or rng.random() < math.exp(delta / temp):
            counts += sj.astype(np.int64) - si
            sel[pos] = j
            in_sel[i], in_sel[j] = False, True
            value += delta
            if value > best_value + 1e-15:
                best_sel, best_value = list(sel), value
    best_value = redundant_coverage(m, best_sel, r)       # recomputed exactly, no drift
    return Selection(tuple(best_sel), best_value, "anneal", evaluations=evaluations,
                     seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- HiGHS

def _highs():
    return new_highs(_MISSING_HIGHS)


def _model(m, k, r, integer, time_limit, memory_limit_bytes=None):
    """Pass the max-coverage programme to a new HiGHS instance.

    Columns: x_0..x_{N-1} (binary when ``integer``), y_0..y_{G-1} (in [0, 1]; binary for r >= 2,
    where a fractional y would credit a group seen by fewer than r cameras). Rows: for each g
    ``r*y_g - sum_{n sees g} x_n <= 0``; then ``sum x_n = k``. Objective: max sum w_g/total y_g."""
    if memory_limit_bytes is not None and model_bytes(m) > memory_limit_bytes:
        raise CellError(f"the max-coverage programme of {m.seen.shape[0]} candidates x {m.seen.shape[1]} importance groups "
                        f"needs about {model_bytes(m) / 1e9:.1f} GB in HiGHS, above the {memory_limit_bytes / 1e9:.1f} GB "
                        f"left for it; choose local-search or lazy-greedy, or raise planner.memory_limit_gb")
    highspy, h = _highs()
    n, g = m.seen.shape
    h.setOptionValue("output_flag", False)
    h.setOptionValue("log_to_console", False)
    h.setOptionValue("time_limit", float(time_limit))
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("mip_abs_gap", 0.0)
    h.setOptionValue("threads", 1)
    per_row = m.seen.sum(axis=1, dtype=np.int64)
    nnz_x = per_row + 1
    nnz = int(nnz_x.sum()) + g
    if nnz >= 2 ** 31 - 1:
        raise CellError(f"the coverage matrix has {nnz} entries, too many for the exact optimizer; "
                        "reduce the candidates or choose another optimizer")
    start = np.empty(n + g + 1, np.int32)
    start[0] = 0
    start[1:n + 1] = np.cumsum(nnz_x)
    start[n + 1:] = start[n] + np.arange(1, g + 1)
    index = np.empty(nnz, np.int32)
    value = np.empty(nnz, np.float64)
    for row in range(n):
        a, b = int(start[row]), int(start[row + 1])
        index[a:b - 1] = np.flatnonzero(m.seen[row])
        index[b - 1] = g
        value[a:b - 1] = -1.0
        value[b - 1] = 1.0
    a = int(start[n])
    index[a:] = np.arange(g, dtype=np.int32)
    value[a:] = float(r)
    cost = np.zeros(n + g)
    cost[n:] = np.asarray(m.weights, np.float64) / m.total
    col_lower = np.zeros(n + g)
    col_upper = np.ones(n + g)
    row_lower = np.full(g + 1, -highspy.kHighsInf)
    row_upper = np.zeros(g + 1)
    row_lower[g] = row_upper[g] = float(k)
    integrality = np.zeros(n + g, np.int32)
    if integer:
        integrality[:n] = int(highspy.HighsVarType.kInteger)
        if r >= 2:
            integrality[n:] = int(highspy.HighsVarType.kInteger)
    if integer and nnz > _PRESOLVE_MAX_NNZ:
        # HiGHS' MIP presolve of a programme this large does not watch the time limit and
        # overruns it many times over (docs/optimizers.md, "exact"); without presolve the
        # solver stops close to the limit
        h.setOptionValue("presolve", "off")
    status = h.passModel(n + g, g + 1, nnz, int(highspy.MatrixFormat.kColwise),
                         int(highspy.ObjSense.kMaximize), 0.0, cost, col_lower, col_upper,
                         row_lower, row_upper, start, index, value, integrality)
    if status == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the max-coverage model")
    return highspy, h


def engine_bytes(n: int, g: int, k: int) -> int:
    """Estimated peak bytes of :func:`exact` (r = 1) on an N x G matrix for ``k`` cameras,
    beside the matrix itself: its transpose and the reduction's copies (bool), the pair table
    (float64 N²), the float blocks of the gain products, and per search depth one child list of
    at most N nodes, each with an allowed-row mask, a residual-group mask and a cap vector."""
    return int(3 * n * g + 8 * n * n + 16 * min(1 << 23, n * g) + max(1, k) * n * (9 * n + g))


def check_matrix_memory(n: int, live_pairs: int, memory_limit_bytes) -> int:
    """Refuse, before it is built, a candidate matrix of ``n`` rows over ``live_pairs`` weighted
    support pairs whose packed signature table (one bit per row and pair, the build's largest
    array before the pairs are merged into groups) would not fit; returns the estimate."""
    need = int(live_pairs) * ((int(n) + 7) // 8) * 2
    if memory_limit_bytes is not None and need > memory_limit_bytes:
        raise CellError(f"the candidate matrix of {n} poses x {live_pairs} importance pairs needs about "
                        f"{need / 1e9:.1f} GB to build, above the {memory_limit_bytes / 1e9:.1f} GB left for it; "
                        "use a coarser candidate spacing or a larger voxel_size, or raise planner.memory_limit_gb")
    return need


def _check_engine_memory(m, k, memory_limit_bytes):
    n, g = m.seen.shape
    need = engine_bytes(n, g, k)
    if memory_limit_bytes is not None and need > memory_limit_bytes:
        raise CellError(f"the exact search over {n} candidates x {g} importance groups for {k} cameras needs about "
                        f"{need / 1e9:.1f} GB, above the {memory_limit_bytes / 1e9:.1f} GB left for it; use a "
                        "coarser candidate spacing, choose local-search, or raise planner.memory_limit_gb")


def _ticker(progress, stage, limit):
    """A tick for the branch and bound: reports elapsed seconds of ``limit`` every 0.2 s (the
    progress callback may raise Cancelled)."""
    if progress is None:
        return None
    t0 = time.perf_counter()
    last = [0.0]

    def tick():
        now = time.perf_counter()
        if now - last[0] >= 0.2:
            last[0] = now
            progress(stage, int(now - t0), max(1, int(limit)))
    return tick


@dataclass(frozen=True)
class _Plain:
    """A bare max-coverage instance (what lazy greedy and local search read of a matrix)."""

    seen: np.ndarray
    weights: np.ndarray
    total: float

    def coverage(self, rows) -> float:
        rows = list(rows)
        if not rows or self.total <= 0:
            return 0.0
        return float(self.weights[self.seen[rows].any(axis=0)].sum()) / self.total


#: Kind of a bound that is the proven optimum (a plan below it is not optimal).
OPTIMUM = "branch and bound: the optimum"


#: A pair table is computed for a restricted instance when N² x groups stays below this
#: (about a second of BLAS on these machines).
_PAIR_TABLE_WORK = 4e10


def _generated(m, k, start, time_limit, progress=None, stage="exact search", best_first=False,
               generate=True) -> tuple:
    """The best ``k`` rows of ``m`` by constraint generation over the groups.

    Any set leaves at least as much unseen over all groups as over a subset C of them, so the
    least unseen weight over C (the branch and bound on the reduced instance restricted to C)
    is a lower bound on the optimum. C starts as the groups ``start`` leaves unseen; while the
    best set T over C misses groups outside C, those join C and the search runs again (the
    bound only rises). When T misses nothing outside C, T is optimal. ``best_first``: the
    searches expand the least bound first (for a bound within a time limit; depth first finds
    good sets sooner, for a proof). ``generate`` False: one search over every group (for a
    matrix that is itself a few groups). Returns ``(rows, coverage, upper bound, proven,
    report)``: rows of ``m``, fractions of ``m.total``."""
    t0 = time.perf_counter()
    n, g = m.seen.shape
    w = np.asarray(m.weights, np.float64)
    live = float(w.sum())
    tolerance = 1e-12 * max(m.total, 0.0)
    best = tuple(sorted(padded_rows(start, k, n)))
    best_unseen = float(w[~m.seen[list(best)].any(axis=0)].sum())
    # groups no row sees stay unseen whatever is chosen (the reduction drops them)
    never = float(w[~m.seen.any(axis=0)].sum())
    lower = never
    in_c = ~m.seen[list(best)].any(axis=0) if generate else np.ones(g, bool)
    rounds, nodes, stop, last = 0, 0, "optimal", {}
    proven = best_unseen - never <= tolerance
    tick = _ticker(progress, stage, time_limit)
    while not proven:
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            stop = "time_limit"
            break
        rounds += 1
        cols = np.flatnonzero(in_c)
        red = reduce(m.seen[:, cols], w[cols], k)
        k_red = min(k, len(red.rows))
        table = None
        if k_red >= 2 and red.seen.shape[1] and len(red.rows) ** 2 * red.seen.shape[1] <= _PAIR_TABLE_WORK:
            table = pair_table(red.seen, red.weights)
        inc = padded_rows(mapped_rows(red, best), k_red, len(red.rows))
        if red.seen.shape[1] and k_red < len(red.rows):
            # the best set over all groups is often poor over C (C is where it failed): a
            # search of C's own gives the branch and bound a far lower incumbent to prune with
            sub = _Plain(red.seen, red.weights, float(red.weights.sum()))
            own = local_search(sub, lazy_greedy(sub, k_red, target=2.0).chosen)
            if len(own.chosen) == k_red and own.coverage > sub.coverage(inc):
                inc = list(own.chosen)
        out = least_unseen(red.seen, red.weights, k_red, start=inc,
                           time_limit=max(0.0, time_limit - (time.perf_counter() - t0)), tolerance=tolerance,
                           pairs=table, tick=tick, best_first=best_first)
        nodes += out.nodes
        last = red.report()
        lower = max(lower, out.lower + never)
        rows = tuple(sorted(padded_rows([int(red.rows[i]) for i in out.rows], k, n)))
        missed = ~m.seen[list(rows)].any(axis=0)
        unseen = float(w[missed].sum())
        if unseen < best_unseen:
            best, best_unseen = rows, unseen
        if not out.proven:
            stop = out.stop
            break
        grow = missed & ~in_c
        if not grow.any():
            proven = True      # T is optimal over C (to the tolerance) and misses nothing outside it
            break
        in_c |= grow
    coverage = m.coverage(best)
    upper = (live - lower) / m.total if m.total > 0 else 0.0
    upper = min(1.0, max(coverage, upper * (1 + 1e-12)))
    if proven:
        upper = coverage
    report = {"method": "branch and bound (least unseen weight) with constraint generation over the groups",
              "rows_before": int(n), "groups_before": int(g), "rows_after": last.get("rows_after"),
              "groups_after": last.get("groups_after"), "dominated_rows": last.get("dominated_rows"),
              "rounds": rounds, "nodes": int(nodes), "stop": "optimal" if proven else stop,
              "seconds": time.perf_counter() - t0}
    return best, coverage, upper, proven, report


def best_rows(m, k, start, time_limit, progress=None, best_first=False, generate=True) -> tuple:
    """``(rows, coverage, upper bound, proven, report)`` of the constraint-generation branch and
    bound for ``k`` rows of ``m`` (r = 1) from ``start`` within ``time_limit`` s; rows of ``m``,
    fractions of ``m.total``. ``best_first`` favours the bound over finding sets (see
    :mod:`camplace.selection.branch`); ``generate`` as for the search itself."""
    k = max(0, min(int(k), m.seen.shape[0]))
    if k == 0 or m.total <= 0 or m.seen.shape[1] == 0:
        rows = tuple(range(k))
        cov = m.coverage(rows) if rows else 0.0
        return rows, cov, cov, True, {}
    if k == 1:
        rows, cov = _best_single(m)
        return rows, cov, cov, True, {"method": "every candidate scored (one camera)"}
    return _generated(m, k, start, time_limit, progress, "upper bound" if best_first else "exact search",
                      best_first=best_first, generate=generate)


def exact(m, k, time_limit=120.0, redundancy=1, memory_limit_bytes=None, progress=None) -> Selection:
    """The best ``k`` rows, proven: for r = 1 the branch and bound of :mod:`camplace.selection.branch`
    on the reduced instance, started from lazy greedy + local search; for r >= 2 the integer
    programme (HiGHS). On the time limit the best set found comes back with status
    ``"time_limit"`` and a proven ``upper_bound``."""
    r = _check_redundancy(redundancy)
    if r >= 2:
        return _exact_highs(m, k, time_limit, r, memory_limit_bytes)
    t0 = time.perf_counter()
    n, g = m.seen.shape
    k = max(0, min(int(k), n))
    if k <= 1 or g == 0 or m.total <= 0:
        rows, cov, _, _, rep = best_rows(m, k, (), 0.0)
        report = dict(rep, rows_before=n, groups_before=g) if rep else None
        return Selection(rows, cov, "optimal", proven_optimal=True, upper_bound=cov, evaluations=n if rep else 0,
                         seconds=time.perf_counter() - t0, report=report)
    _check_engine_memory(m, k, memory_limit_bytes)
    warm = lazy_greedy(m, k, target=2.0)
    start = padded_rows(warm.chosen, k, n)
    ls = local_search(m, start) if k < n else warm
    rows, cov, upper, proven, rep = _generated(m, k, ls.chosen, time_limit - (time.perf_counter() - t0), progress)
    if cov < ls.coverage:                     # never worse than the start (the search is exact)
        rows, cov = tuple(sorted(ls.chosen)), ls.coverage
    rep["start"] = {"lazy_greedy": warm.coverage, "local_search": ls.coverage}
    return Selection(rows, cov, "optimal" if proven else "time_limit", proven_optimal=proven, upper_bound=upper,
                     evaluations=warm.evaluations + ls.evaluations, seconds=time.perf_counter() - t0, report=rep)


def _best_single(m) -> tuple:
    """((row,), coverage) of the single row seeing the most weight (exact float64 sums; ties:
    the lowest row) — every row scored, so proven."""
    gains = _matvec(m.seen, np.asarray(m.weights, np.float64))
    best = int(np.argmax(gains))
    return (best,), m.coverage([best])


def search_bound(m, selection, k, time_limit=5.0, memory_limit_bytes=None, progress=None) -> tuple:
    """(upper bound on the best ``k``-row coverage of ``m``, proven, report): :func:`best_rows`
    favouring the bound, stopped at ``time_limit`` s, started from ``selection``."""
    if min(int(k), m.seen.shape[0]) >= 2:
        _check_engine_memory(m, k, memory_limit_bytes)
    _, _, upper, proven, rep = best_rows(m, k, selection, time_limit, progress, best_first=True)
    return upper, proven, rep


def _exact_highs(m, k, time_limit, r, memory_limit_bytes) -> Selection:
    """The max-coverage integer programme (r >= 2), solved by HiGHS (MIP gap 0, warm start from lazy
    greedy). On the time limit the best incumbent comes back with status ``"time_limit"`` and
    the solver's dual bound as ``upper_bound``."""
    t0 = time.perf_counter()
    n, g = m.seen.shape
    k = max(0, min(int(k), n))
    highspy, _ = _highs()          # fail early, with the CellError, when highspy is missing
    warm = lazy_greedy(m, k, target=2.0, redundancy=r)
    if k == 0 or g == 0 or m.total <= 0:
        return Selection(warm.chosen, warm.coverage, "optimal", proven_optimal=True,
                         upper_bound=warm.coverage, seconds=time.perf_counter() - t0)
    start = padded_rows(warm.chosen, k, n)
    _, h = _model(m, k, r, True, max(0.0, time_limit - (time.perf_counter() - t0)), memory_limit_bytes)
    counts = _counts(m, start)
    y = (counts >= r).astype(np.float64)
    x = np.zeros(n)
    x[start] = 1.0
    h.setSolution(n + g, np.arange(n + g, dtype=np.int32), np.concatenate([x, y]))
    h.run()
    model_status = h.getModelStatus()
    info = h.getInfo()
    sol = np.asarray(h.getSolution().col_value, np.float64)
    chosen = tuple(int(i) for i in np.flatnonzero(sol[:n] > 0.5)) if len(sol) >= n else ()
    coverage = redundant_coverage(m, chosen, r) if chosen else 0.0
    warm_cov = redundant_coverage(m, start, r)
    if len(chosen) != k or coverage < warm_cov:
        chosen, coverage = tuple(start), warm_cov
    optimal = model_status == highspy.HighsModelStatus.kOptimal
    dual = float(info.mip_dual_bound)
    if optimal:
        ub = coverage
        status = "optimal"
    else:
        ub = dual if math.isfinite(dual) else 1.0
        ub = min(1.0, max(coverage, ub + _BOUND_SLACK))
        status = "time_limit" if model_status == highspy.HighsModelStatus.kTimeLimit else \
            f"highs:{h.modelStatusToString(model_status)}"
        if r == 1:
            ub = min(ub, max(coverage, submodular_bound(m, chosen, k)))
            if warm.upper_bound is not None and len(warm.chosen) == k:
                ub = min(ub, max(coverage, warm.upper_bound))
    return Selection(tuple(sorted(chosen)), coverage, status, proven_optimal=optimal,
                     upper_bound=ub, evaluations=warm.evaluations,
                     seconds=time.perf_counter() - t0)


def lp_bound(m, k, time_limit=60.0, memory_limit_bytes=None) -> float:
    """The LP relaxation of the max-coverage programme (r = 1): an upper bound on the best
    ``k``-camera coverage. If the LP does not finish in time, the trivial bound (the ``k``
    largest single-camera coverages) comes back instead."""
    n, g = m.seen.shape
    k = max(0, min(int(k), n))
    highspy, _ = _highs()
    if k == 0 or g == 0 or m.total <= 0:
        return 0.0 if k == 0 or m.total <= 0 else 0.0
    _, h = _model(m, k, 1, False, time_limit, memory_limit_bytes)
    h.run()
    if h.getModelStatus() == highspy.HighsModelStatus.kOptimal:
        return min(1.0, float(h.getInfo().objective_function_value) + _BOUND_SLACK)
    single = _matvec(m.seen, np.asarray(m.weights, np.float64)) / m.total
    return min(1.0, float(np.sort(single)[::-1][:k].sum()))


# ----------------------------------------------------------------------------- bounds

def submodular_bound(m, selection, k) -> float:
    """f(S) + the sum of the ``k`` largest marginal gains w.r.t. S (Nemhauser–Wolsey; r = 1):
    an upper bound on the best ``k``-camera coverage."""
    sel = _rows(selection)
    if m.total <= 0:
        return 0.0
    counts = _counts(m, sel)
    value = _value(m, counts, 1)
    remaining = np.where(counts > 0, 0.0, np.asarray(m.weights, np.float64))
    gains = _matvec(m.seen, remaining) / m.total
    k = max(0, int(k))
    top = np.sort(gains)[::-1][:k]
    return min(1.0, value + float(top.sum()) * (1 + 1e-12))


def upper_bound(m, selection, k, use_lp=True, memory_limit_bytes=None, time_limit=5.0) -> tuple:
    """(value, kind): the tightest of the bounds on the best ``k``-camera coverage (r = 1) —
    the submodular one around ``selection``, the branch and bound's (every row for one camera;
    else the constraint-generation search stopped at ``time_limit`` s, kind "branch and bound",
    :data:`OPTIMUM` when it proved the bound is the optimum) and, with ``use_lp``, the LP
    relaxation where it fits ``memory_limit_bytes`` (skipped without highspy)."""
    best = (submodular_bound(m, selection, k), "submodular")
    try:
        value, proven, _ = search_bound(m, selection, k, time_limit=time_limit, memory_limit_bytes=memory_limit_bytes)
    except CellError:
        value, proven = None, False
    if value is not None and value <= best[0]:
        best = (value, OPTIMUM if proven else "branch and bound")
    if use_lp and best[1] != OPTIMUM:
        try:
            lp = lp_bound(m, k, memory_limit_bytes=memory_limit_bytes)
        except CellError:
            lp = None
        if lp is not None and lp < best[0]:
            best = (lp, "lp")
    return best


# ----------------------------------------------------------------------------- fewest cameras

def min_cameras(m, target, k_max, time_limit=120.0, memory_limit_bytes=None, progress=None) -> tuple:
    """Fewest cameras (r = 1) reaching ``target`` coverage, at most ``k_max``.

    Returns ``(count or None, Selection, proof)``. For each count from 1 up, lazy greedy and
    then local search from it; the first count whose set reaches the target is the candidate
    answer. Then the exact search (:func:`exact`'s branch and bound) at one camera fewer: if it
    finds a set reaching the target that count is the answer and the one below is tried in
    turn; if its proven bound stays below the target, fewer cameras cannot (coverage never
    falls with a camera added). When no count up to ``k_max`` reaches the target by search,
    the exact search at ``k_max`` decides. ``proof`` says which count was ruled out and by what
    bound, or which count could not be ruled out within ``time_limit`` and how far its bound is.
    """
    t0 = time.perf_counter()
    n = m.seen.shape[0]
    k_max = max(0, min(int(k_max), n))
    if target <= _REACH:
        return 0, Selection((), 0.0, "optimal", proven_optimal=True), "no camera is needed"

    def left():
        return max(0.0, time_limit - (time.perf_counter() - t0))

    def exact_at(k):
        if k == 1:
            rows, cov = _best_single(m)
            return Selection(rows, cov, "optimal", proven_optimal=True, upper_bound=cov)
        _check_engine_memory(m, k, memory_limit_bytes)
        start = searched[k].chosen if k in searched else padded_rows(greedy_all.chosen[:k], k, n)
        rows, cov, upper, proven, rep = _generated(m, k, start, left(), progress, f"exact search, {k} cameras")
        return Selection(rows, cov, "optimal" if proven else "time_limit", proven_optimal=proven,
                         upper_bound=upper, report=rep)

    greedy_all = lazy_greedy(m, k_max, target=2.0)
    searched = {}
    count = None
    for k in range(1, k_max + 1):
        prefix = padded_rows(greedy_all.chosen[:k], k, n)
        sel = local_search(m, prefix) if k < n else Selection(tuple(prefix), m.coverage(prefix), "lazy-greedy")
        searched[k] = sel
        if sel.coverage >= target - _REACH:
            count = k
            break
    if count is None:
        try:
            e = exact_at(k_max) if k_max >= 1 else Selection((), 0.0, "optimal", proven_optimal=True, upper_bound=0.0)
        except CellError as exc:
            best = searched.get(k_max, greedy_all)
            return None, best, (f"no selection of at most {k_max} cameras reaching {target:.6f} was found; "
                                f"not proven impossible: {exc}")
        if e.coverage >= target - _REACH:
            count, searched[k_max] = k_max, e
        elif e.upper_bound is not None and e.upper_bound < target - _REACH:
            how = "the optimum" if e.proven_optimal else "a proven bound"
            return None, e, (f"{k_max} cameras cannot reach {target:.6f}: {how} is {e.upper_bound:.6f} "
                             f"(branch and bound)")
        else:
            return None, e, (f"no selection of at most {k_max} cameras reaching {target:.6f} was found; "
                             f"not proven impossible within the time limit: the best {k_max} cameras found cover "
                             f"{e.coverage:.6f}, the proven bound is {e.upper_bound:.6f}")
    answer = searched[count]
    how_found = "local search" if answer.report is None else "the exact search"
    proof = f"{how_found} reaches {answer.coverage:.6f} with {count} cameras"
    while count >= 2:
        if left() <= 0:
            return count, answer, proof + (f"; not proven minimal: {count - 1} cameras could not be ruled out "
                                           "within the time limit")
        try:
            e = exact_at(count - 1)
        except CellError as exc:
            return count, answer, proof + f"; not proven minimal: {exc}"
        if e.coverage >= target - _REACH:
            count, answer = count - 1, e
            proof = f"the exact search reaches {e.coverage:.6f} with {count} cameras"
            continue
        if answer.report is None and e.report is not None:
            # plan.json shows the search that settled the count (rows and groups it reduced to)
            answer = dataclasses.replace(answer, report=dict(e.report, settles=f"{count - 1} cameras"))
        if e.upper_bound is not None and e.upper_bound < target - _REACH:
            how = "their optimum" if e.proven_optimal else "a proven bound on their optimum"
            return count, answer, proof + f"; {count - 1} cameras cannot: {how} is {e.upper_bound:.6f}"
        return count, answer, proof + (f"; not proven minimal: {count - 1} cameras could not be ruled out within "
                                       f"the time limit (best found {e.coverage:.6f}, bound {e.upper_bound:.6f}, "
                                       f"{100 * (e.upper_bound - target):.4g} % above the target)")
    return count, answer, proof + ("; fewer cannot: no camera sees nothing" if count == 1 else "")
