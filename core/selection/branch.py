"""Branch and bound for weighted maximum coverage, written as *least unseen weight*.

Choosing ``k`` rows of a bool matrix ``seen`` (N, G) to cover the most weight is the same as
choosing them to leave the least weight unseen: u(S) = Σ_g w_g [no row of S sees g]. The
planner's optima leave very little unseen (a few tenths of a percent with two cameras, less than
a hundredth with three), and that is what makes a combinatorial search practical where the
integer programme is not (HiGHS' LP relaxation of a dense max-coverage matrix is weak; see
docs/optimizers.md, "exact"):

- **Must-cover groups.** Once a set S* with u(S*) = U is known, any group heavier than U must be
  seen by every better set. A node branches on the uncovered must-cover group with the fewest
  allowed rows that see it (one child per such row), so near the optimum the search is a small
  hitting-set search; where no group is that heavy it branches on every allowed row.
- **Submodular bounds.** A node S with d rows still to choose cannot end below
  u(S) − (the d largest gains of single rows w.r.t. S); its children are ordered by gain and
  their bounds use the gains computed once at the parent.
- **Pair table.** With P[x, y] = w(unseen by x and by y), the gain of a row y after any set
  holding x is at most P[x, x] − P[x, y]; a child's bound then takes, per later row, the least
  of these over the rows already chosen, without computing the child's residual.
- **Leaves** (one row left) are exact: the best last row is the one with the largest gain.

Children exclude the rows of their earlier siblings, so each k-set is reached at most once.
The search is depth-first with an explicit stack; when it stops early (time limit, node limit)
the least bound over the open nodes and the incumbent is a proven lower bound on the optimum.
Ties are broken by the lowest rows (stable sorts), so the result is deterministic.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import numpy as np

#: Elements of a (rows x groups) block converted to float64 at a time (~64 MB).
_BLOCK = 1 << 23
#: Heaviest residual groups in a two-rows-left pair table (rows x this many float64).
_PAIR_COLUMNS = 256
#: Pairs evaluated exactly at a time.
_PAIR_BATCH = 256
#: Pairs below the bound a pair table may leave without being widened to more groups.
_PAIR_LIVE = 20_000
#: How much cheaper one multiply-add of the float32 gram is than one element of an exact
#: pair check (measured on these machines, roughly).
_GRAM_ADVANTAGE = 0.125


@dataclass(frozen=True)
class Search:
    """Outcome of :func:`least_unseen`: ``rows`` (sorted) of the best set found, its unseen
    weight ``unseen``, a proven lower bound ``lower`` on the least unseen weight of any set of
    ``k`` rows (``lower == unseen`` when proven), ``proven``, the ``nodes`` expanded, ``stop``
    (``"optimal"``, ``"time_limit"`` or ``"cancelled"``) and wall ``seconds``."""

    rows: tuple
    unseen: float
    lower: float
    proven: bool
    nodes: int
    stop: str
    seconds: float


def pair_table(seen: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """P (N, N) float64: P[x, y] = Σ_g w_g [x does not see g and y does not see g].

    The diagonal is each row's own unseen weight. Computed in column blocks with BLAS; the
    products of 0/1 entries and positive weights are summed in float64 (relative error about
    G · 1e-16, far below the tolerances the callers use)."""
    n, g = seen.shape
    out = np.zeros((n, n), np.float64)
    step = max(1, _BLOCK // max(n, 1))
    w = np.asarray(weights, np.float64)
    root = np.sqrt(w)
    for a in range(0, g, step):
        # z @ z.T of one array: numpy hands it to BLAS' symmetric rank-k update (half the work)
        z = (~seen[:, a:a + step]).astype(np.float64) * root[a:a + step]
        out += z @ z.T
    return out


def _upper_gains(seen_t, rows, cols, w_res) -> np.ndarray:
    """Upper bounds on the gains of ``rows``: Σ over ``cols`` of w where the row sees the
    group, summed in float32 (fast) and inflated by the worst-case float32 error of a sum of
    len(cols) positive terms (Higham's γ_n), so that every bound built on them stays valid."""
    out = np.zeros(len(rows), np.float64)
    if len(cols) == 0 or len(rows) == 0:
        return out
    w32 = w_res.astype(np.float32)
    step = max(1, _BLOCK // max(len(rows), 1))
    for a in range(0, len(cols), step):
        block = seen_t[cols[a:a + step]][:, rows].astype(np.float32)
        out += (w32[a:a + step] @ block).astype(np.float64)
    inflate = 1.0 + (len(cols) + 4) * 2.0 ** -23
    return out * inflate + 1e-300


def _exact_gains(seen, rows, cols, w_res) -> np.ndarray:
    """The gains of ``rows`` over ``cols`` in float64 (few rows: the leaves' finalists)."""
    if len(rows) == 0 or len(cols) == 0:
        return np.zeros(len(rows), np.float64)
    return seen[rows][:, cols].astype(np.float64) @ w_res


def unseen_weight(seen: np.ndarray, weights: np.ndarray, rows) -> float:
    """Weight of the groups no row of ``rows`` sees."""
    rows = list(rows)
    if not rows:
        return float(np.asarray(weights, np.float64).sum())
    return float(np.asarray(weights, np.float64)[~seen[rows].any(axis=0)].sum())


def least_unseen(seen: np.ndarray, weights: np.ndarray, k: int, start=(), time_limit: float = 60.0,
                 tolerance: float = 0.0, pairs: np.ndarray | None = None, tick=None,
                 node_limit: int | None = None, best_first: bool = False) -> Search:
    """The ``k`` rows of ``seen`` (N, G bool) that leave the least ``weights`` (G,) unseen.

    ``start``: rows of a known good set (the incumbent; padded to ``k`` rows). ``tolerance``:
    a set counts as better only if it leaves more than this much less unseen (same units as the
    weights; the proof is then "optimal to within ``tolerance``"). ``pairs``: :func:`pair_table`
    of the same matrix, if computed (it settles two-row problems at the root and caps gains). ``tick()`` is
    called between nodes and may raise to cancel (the exception propagates). Stops at
    ``time_limit`` seconds or ``node_limit`` expanded nodes with the best set found and a
    proven lower bound. ``best_first``: expand the open node of least bound first (the lower
    bound of a stopped search rises fastest), instead of depth first (good sets found soonest).
    """
    t0 = time.perf_counter()
    seen = np.ascontiguousarray(seen, bool)
    w = np.asarray(weights, np.float64)
    n, g = seen.shape
    k = max(0, min(int(k), n))
    if k == 0 or g == 0:
        u = float(w.sum()) if k == 0 else 0.0
        return Search(tuple(range(k)), u, u, True, 0, "optimal", time.perf_counter() - t0)
    inc = padded_rows(start, k, n)
    best_rows, best = tuple(sorted(inc)), unseen_weight(seen, w, inc)
    # the pair table is summed in float64 in another order than the exact sums: its bounds are
    # widened by a relative 1e-9 of the row's own unseen weight (its error is ~G * 1e-16)
    diag = np.diag(pairs).copy() if pairs is not None else None
    seen_t = np.ascontiguousarray(seen.T)
    # Stack entries: (bound, chosen rows, allowed mask, unseen mask of the chosen rows, cap
    # vector: cap[y] >= the gain of row y after the chosen rows, from the pair table, or None).
    root = (0.0, (), np.ones(n, bool), np.ones(g, bool), None)
    stack = [(0.0, 0, root)] if best_first else [root]
    seq = 0
    nodes = 0
    stop = "optimal"
    open_bound = None
    while stack:
        if time.perf_counter() - t0 > time_limit or (node_limit is not None and nodes >= node_limit):
            stop = "time_limit"
            open_bound = min(e[0] for e in stack)
            break
        if tick is not None:
            tick()
        bound, chosen, allowed, residual, cap = heapq.heappop(stack)[2] if best_first else stack.pop()
        if bound >= best - tolerance:
            continue
        nodes += 1
        d = k - len(chosen)
        cols = np.flatnonzero(residual)
        w_res = w[cols]
        u_s = float(w_res.sum())
        if u_s <= 0.0:
            best_rows, best = tuple(sorted(padded_rows(chosen, k, n))), 0.0
            continue
        if cap is not None:
            # exact u(S) against the pair-table caps (the parent's float32 gains were widened)
            later = np.maximum(cap[allowed], 0.0)
            if len(later) < d:
                continue
            most = float(later.max()) if d == 1 else float(np.sort(later)[::-1][:d].sum())
            if u_s - most >= best - tolerance:
                continue
        heavy_cols = cols[w_res >= best - tolerance]
        if d == 2:
            found, lower = _best_pair(seen_t, np.flatnonzero(allowed), cols, w_res, best - tolerance,
                                      t0 + time_limit, pairs if not chosen else None)
            if found is not None:
                best_rows = tuple(sorted(chosen + found[0]))
                best = unseen_weight(seen, w, best_rows)
            if lower is not None:
                # the pair stage ran out of time: the node stays open with this bound
                stop = "time_limit"
                open_bound = min([lower] + [e[0] for e in stack])
                break
            continue
        if d == 1:
            # the last row must see every heavy group left; the best of those is exact
            ok = allowed.copy()
            if len(heavy_cols):
                ok &= np.logical_and.reduce(seen_t[heavy_cols], axis=0)
            rows = np.flatnonzero(ok)
            if len(rows) == 0:
                continue
            gains = _exact_gains(seen, rows, cols, w_res)
            j = int(np.argmax(gains))
            if u_s - float(gains[j]) < best - tolerance:
                best_rows = tuple(sorted(chosen + (int(rows[j]),)))
                best = unseen_weight(seen, w, best_rows)
            continue
        rows = np.flatnonzero(allowed)
        if len(rows) < d:
            continue
        gains = _upper_gains(seen_t, rows, cols, w_res)
        order = np.argsort(-gains, kind="stable")           # largest gain first, ties: lowest row
        sorted_gains = gains[order]
        if u_s - float(sorted_gains[:d].sum()) >= best - tolerance:
            continue            # d rows add at most their d largest single gains
        if len(heavy_cols):
            # every better set sees each heavy group: branch on the one the fewest allowed rows see
            sub = seen_t[heavy_cols][:, rows]
            counts = sub.sum(axis=1)
            if counts.min() == 0:
                continue
            branch = np.flatnonzero(sub[int(np.argmin(counts))])
            branch = branch[np.argsort(-gains[branch], kind="stable")]
            by_order = False
        else:
            branch, by_order = order, True
        rank = np.empty(len(rows), np.int64)
        rank[order] = np.arange(len(rows))
        top_d1 = float(sorted_gains[:d - 1].sum())
        top_d = float(sorted_gains[:d].sum())
        children = []
        removed = np.zeros(len(rows), bool)
        for pos, j in enumerate(branch):
            gj = float(gains[j])
            if by_order:
                # the earlier siblings (the larger gains) are excluded from this child
                rest = float(sorted_gains[pos + 1:pos + d].sum())
            else:
                # ignoring the excluded siblings only weakens the bound
                rest = top_d1 if rank[j] >= d - 1 else top_d - gj
            child_bound = max(0.0, u_s - gj - rest)
            removed[j] = True
            if child_bound >= best - tolerance:
                if by_order:
                    break                # later siblings have smaller gains and fewer rows left
                continue
            r = int(rows[j])
            child_allowed = allowed.copy()
            child_allowed[rows[removed]] = False
            child_cap = None
            if pairs is not None:
                # after any set holding r, row y gains at most P[r, r] - P[r, y]
                own = diag[r] - pairs[r] + 1e-9 * diag[r]
                child_cap = own if cap is None else np.minimum(cap, own)
                later = child_cap[child_allowed]
                if len(later) < d - 1:
                    continue
                later = np.maximum(later, 0.0)
                most = float(later.max()) if d == 2 else float(np.sort(later)[::-1][:d - 1].sum())
                child_bound = max(child_bound, u_s - gj - most)
                if child_bound >= best - tolerance:
                    continue
            child_residual = residual.copy()
            child_residual[cols[seen[r, cols]]] = False
            children.append((child_bound, chosen + (r,), child_allowed, child_residual, child_cap))
        if best_first:
            for child in children:
                seq += 1
                heapq.heappush(stack, (child[0], seq, child))
        else:
            stack.extend(reversed(children))
    seconds = time.perf_counter() - t0
    if stop == "time_limit" and open_bound is None:
        open_bound = min(e[0] for e in stack) if stack else best
    if stop == "optimal":
        return Search(best_rows, best, max(0.0, best - tolerance), True, nodes, stop, seconds)
    lower = max(0.0, min(best, open_bound))
    return Search(best_rows, best, lower, best - lower <= tolerance, nodes, stop, seconds)


def _best_pair(seen_t, rows, cols, w_res, beat, deadline, pairs=None) -> tuple:
    """The pair of ``rows`` leaving the least of ``w_res`` (on ``cols``) unseen, if below ``beat``.

    Lower bounds for every pair at once come from a pair table (``pairs``, the full one, when
    the residual is the whole matrix; otherwise one over the heaviest residual groups, from
    :data:`_PAIR_COLUMNS` up and widened while too many pairs stay below ``beat`` — the lighter
    groups can only add unseen weight). Where a residual group is heavier than ``beat`` one row
    of any better pair sees it, so only the rows seeing the heavy group fewest rows see are paired
    with the rest. The pairs whose bound is below ``beat`` are then evaluated exactly, least
    bound first, until the next bound cannot beat the best found. Returns ``((b, c), unseen)``
    or None, and the least bound still unexamined when ``deadline`` passed (None when done)."""
    r = len(rows)
    if r < 2:
        return None, None
    zt = ~seen_t[cols][:, rows]                          # (|R|, r): residual groups rows miss
    heavy = np.flatnonzero(w_res >= beat)
    if len(heavy):
        counts = r - zt[heavy].sum(axis=1)
        if counts.min() == 0:
            return None, None
        first = np.flatnonzero(~zt[heavy[int(np.argmin(counts))]])
    else:
        first = np.arange(r)
    if pairs is not None:
        lower_all = pairs[np.ix_(rows[first], rows)] * (1.0 - 1e-9)
    else:
        order = np.argsort(-w_res, kind="stable")
        width = _PAIR_COLUMNS
        while True:
            top = order[:width]
            z = zt[top].astype(np.float32) * np.sqrt(w_res[top]).astype(np.float32)[:, None]
            gram = (z[:, first].T @ z).astype(np.float64)          # (|first|, r)
            # float32 sums of len(top) positive terms: relative error below (n + 3) 2^-23
            lower_all = gram * (1.0 - (len(top) + 3) * 2.0 ** -23)
            live = np.count_nonzero(lower_all < beat)
            # widen while checking the pairs left one by one (a bool AND and a float64 dot over
            # every residual group each) would cost more than a four times wider float32 gram
            if width >= len(cols) or live <= _PAIR_LIVE or \
                    live * len(cols) <= _GRAM_ADVANTAGE * len(first) * r * min(4 * width, len(cols)):
                break
            width *= 4
    lower_all -= 1e-300
    mask = lower_all < beat
    # each pair once: a row of ``first`` with a later row, or with any row outside ``first``
    in_first = np.zeros(r, bool)
    in_first[first] = True
    mask &= ~in_first[None, :] | (first[:, None] < np.arange(r)[None, :])
    mask[np.arange(len(first)), first] = False
    iu, ju = np.nonzero(mask)
    if len(iu) == 0:
        return None, None
    lower = lower_all[iu, ju]
    by_bound = np.argsort(lower, kind="stable")
    iu, ju, lower = first[iu[by_bound]], ju[by_bound], lower[by_bound]
    unseen_rows = np.ascontiguousarray(zt.T)            # (r, |R|): exact sums below
    found = None
    for a in range(0, len(iu), _PAIR_BATCH):
        if lower[a] >= beat:
            break
        if time.perf_counter() > deadline:
            return found, float(min(lower[a], beat))
        b, c = iu[a:a + _PAIR_BATCH], ju[a:a + _PAIR_BATCH]
        unseen = (unseen_rows[b] & unseen_rows[c]).astype(np.float64) @ w_res
        j = int(np.argmin(unseen))
        if unseen[j] < beat:
            beat = float(unseen[j])
            found = ((int(rows[b[j]]), int(rows[c[j]])), beat)
    return found, None


def padded_rows(rows, k, n) -> list:
    """``rows`` without repeats or rows outside 0..n-1, cut to ``k`` and filled up to ``k``
    with the lowest other rows (a start set for a search of exactly ``k`` rows)."""
    out = [r for r in dict.fromkeys(int(r) for r in rows) if 0 <= r < n][:k]
    taken = set(out)
    for r in range(n):
        if len(out) >= k:
            break
        if r not in taken:
            out.append(r)
            taken.add(r)
    return out
