"""The n-sensor set of least J (eq. 20 of Stähr et al. 2014) with HiGHS integer programmes.

J(S) = (w_HS · HS(S) − w_FA · FA(S)) / norm, with HS(S) the KSDF of the human-cell bits no pose
of S sees (all configurations) and FA(S) the KSDF of the union of the poses' free cells (all
configurations). The free cells of one pose are expensive to produce
(:attr:`camplace.mobile.search.SearchInput.fa_set`, milliseconds a pose) and number thousands,
so no programme holds them for every valid pose. Two bounds work together:

- the **surrogate** over the valid poses: binary x_v, Σ x_v = n; per human-bit group h (bits
  merged when the same poses see them, KSDF summed) z_h ≤ Σ_{v sees h} x_v, z_h ∈ [0, 1];
  maximise w_HS Σ KSDF_h z_h + w_FA Σ FA(v) x_v. Σ_{v ∈ S} FA(v) ≥ FA(S), so its optimum bounds
  J from below. When a full cover exists and must win — w_HS · (least group KSDF) > w_FA · (the
  n largest single FAs): eq. 20's order — the human groups are covering rows instead.
- the **exact** optimum within a small candidate set C: every n-subset of C enumerated, a
  subset scored exactly (its free-cell union) only when its bound (exact HS, summed FA) beats
  the best J known; past :data:`ENUMERATE_LIMIT` subsets an exact programme over C (free-cell
  columns u_c ≤ Σ x_v) instead.

:func:`solve` starts from the incumbent (greedy's set, improved by swaps) and C = its poses and
their signature siblings, then alternates: the best set within C; the surrogate over the sets
holding a pose outside C, with its objective cut off at the best J (a row), so "infeasible"
proves that no such set beats it. A surrogate set joins C (with its siblings) and the two are
solved again until the cut-off surrogate is infeasible or its bound is within :data:`GAP` of
the best J. Every set is re-scored with the exact J (``fa_union``), so a reported J never comes
from the solver.

Reductions, each sound for the surrogate it is applied to (a set that beats the best J keeps
beating it after the swap or is impossible):

- human bits no pose sees are a constant HS, bits every pose sees a constant 0; columns with
  the same pose set are merged, their KSDF summed;
- dominance (:func:`dominated`): a pose outside C with n dominators outside C — a strict
  superset of its human bits and as much FA, or the same bits and more FA — is dropped: a set
  holding it misses one of them, which replaces it;
- bounds per pose: a set holding v sees at most W(v) plus the n − 1 largest gains of the other
  kept poses over v's bits (:func:`_pair_filter`; for n = 2 the exact best partner), capped by
  what the previous count's optimum allows n − 1 poses to see, and at most FA(v) plus the
  n − 1 largest other FAs; a pose whose best such set cannot beat the best J is dropped;
- exact programme over a large C: a pose of C whose human bits and free cells are a subset of
  another's is never needed (:func:`undominated`).

:func:`cover_exists` decides whether some n poses see every coverable human bit (a programme
over the poses whose signature no other contains); :func:`camplace.mobile.search.plan_sensors`
uses it to hand full-cover counts to the hand-written cover searches, which the measurements
found faster there (docs/mobile_manipulator.md).

Solver settings: one thread and a fixed seed (deterministic results), mip_rel_gap = :data:`GAP`,
the objective scaled by norm / w_FA so free-area coefficients are KSDF sums (not 1e-6 numbers
that would sit at HiGHS' tolerances), and the constant part of J added outside the solver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import CellError
from ..highs import new_highs

#: Estimated HiGHS bytes per matrix entry of a programme (as camplace.selection.maxcover's).
BYTES_PER_ENTRY = 150
#: Most matrix entries the exact programme may have (about 1.5 GB at :data:`BYTES_PER_ENTRY`).
MAX_ENTRIES = 10_000_000
#: Relative optimality gap: HiGHS' mip_rel_gap, and a set counts as proven optimal when its J is
#: within GAP × (the size of the varying part of J) of the lower bound.
GAP = 1e-9

_MISSING_HIGHS = "the sensor-set programme needs highspy (pip install highspy)"


@dataclass(frozen=True)
class Outcome:
    """What :func:`solve` found: ``rows`` (sorted valid-pose rows of the best set, or None when
    neither the incumbent nor a programme gave one), ``cost`` its exact J, ``proven``,
    ``bound`` a lower bound on J over every n-set (−inf when none is known), ``note`` why not
    proven, ``rounds`` (best sets within C found), ``candidates`` (the final size of C),
    ``surrogate_poses`` (poses in the last surrogate after its reductions, of ``valid_poses``)."""

    rows: tuple | None
    cost: float
    proven: bool
    bound: float
    note: str
    rounds: int
    candidates: int
    surrogate_poses: int
    valid_poses: int


def _highs(time_limit: float):
    highspy, h = new_highs(_MISSING_HIGHS)
    for name, value in (("output_flag", False), ("log_to_console", False), ("mip_rel_gap", GAP),
                        ("mip_abs_gap", 0.0), ("threads", 1), ("random_seed", 0),
                        ("time_limit", max(0.01, float(time_limit)))):
        h.setOptionValue(name, value)
    return highspy, h


def _watch(h, tick, box) -> None:
    """Let ``tick()`` (which may raise Cancelled) run from inside HiGHS' branch and bound: the
    exception is kept in ``box`` and HiGHS is told to stop."""
    try:
        from highspy._core import cb
    except ImportError:
        return

    def callback(kind, message, data_out, data_in, user):
        try:
            tick()
        except BaseException as exc:          # noqa: BLE001 - re-raised after run()
            box.append(exc)
            data_in.user_interrupt = True

    h.setCallback(callback, None)
    h.startCallback(cb.HighsCallbackType.kCallbackMipInterrupt)


def merge_columns(seen: np.ndarray, weights: np.ndarray) -> tuple:
    """Columns of ``seen`` (R, K) bool merged over identical row sets, numbered by their first
    column: (seen (R, G) of the columns some but not every row sees, their summed weights (G,),
    weight of the columns no row sees, weight of the columns every row sees)."""
    weights = np.asarray(weights, np.float64)
    r, k = seen.shape
    count = seen.sum(axis=0)
    none_w = float(weights[count == 0].sum())
    every_w = float(weights[(count == r) & (r > 0)].sum())
    live = np.flatnonzero((count > 0) & (count < r))
    if len(live) == 0:
        return np.zeros((r, 0), bool), np.zeros(0), none_w, every_w
    packed = np.ascontiguousarray(np.packbits(seen[:, live], axis=0).T)     # one signature per column
    keys = packed.view(np.dtype((np.void, packed.shape[1]))).reshape(-1)      # sorted as bytes: fast
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    groups = rank[inverse]
    return seen[:, live[first[order]]], np.bincount(groups, weights=weights[live], minlength=len(order)), \
        none_w, every_w


def _fa_columns(inp, rows, store: dict) -> tuple:
    """Free-cell columns of ``rows`` merged over identical pose sets: (seen (R, G), weights (G,),
    weight every row sees). ``store`` keeps each row's (ids, weights) between calls."""
    parts = []
    for r in rows:
        r = int(r)
        if r not in store:
            store[r] = inp.fa_set(r)
        parts.append(store[r])
    if not parts:
        return np.zeros((0, 0), bool), np.zeros(0), 0.0
    dense, weight = free_cell_matrix(parts)
    seen, gw, _, every = merge_columns(dense, weight)
    return seen, gw, every


def free_cell_matrix(parts) -> tuple:
    """(dense (R, K) bool, weights (K,)) of the free cells of R poses, each given as
    ``inp.fa_set`` returns it (cell ids, their weights): one column per cell any pose has,
    ascending by id."""
    ids = np.concatenate([np.asarray(p[0], np.int64) for p in parts])
    used, first = np.unique(ids, return_index=True)
    weight = np.concatenate([np.asarray(p[1], np.float64) for p in parts])[first]
    dense = np.zeros((len(parts), len(used)), bool)
    for i, (c, _) in enumerate(parts):
        dense[i, np.searchsorted(used, np.asarray(c, np.int64))] = True
    return dense, weight


def undominated(blocks: list, n: int) -> np.ndarray:
    """Bool (R,): rows kept when those whose columns (all ``blocks``, each (R, G_b) bool) are a
    subset of another kept row's are dropped; of identical rows the first stays; at least ``n``
    rows are kept."""
    r = blocks[0].shape[0]
    parts = [b for b in blocks if b.shape[1]]
    keep = np.ones(r, bool)
    if r <= n or not parts:
        return keep
    full = np.concatenate(parts, axis=1)
    words = np.packbits(full, axis=1)
    count = full.sum(axis=1)
    for v in np.lexsort((np.arange(r), count)):          # smallest first: the dominated go early
        if keep.sum() <= n:
            break
        others = keep.copy()
        others[v] = False
        sup = np.all((words[v] & ~words[others]) == 0, axis=1)
        if not sup.any():
            continue
        cand = np.flatnonzero(others)[sup]
        # a strict superset, or an identical row of lower index (the first of identical rows stays)
        if ((count[cand] > count[v]) | (cand < v)).any():
            keep[v] = False
    return keep


def _run(n, blocks, x_cost, outside, time_limit, warm, tick, cutoff=None):
    """Build and solve one programme, minimising its (scaled) objective. ``blocks``: list of
    (seen (R, G) bool, cost (G,) or None): with a cost, G continuous columns y_g ∈ [0, 1] with
    y_g ≤ Σ_{r sees g} x_r and that cost; without, covering rows Σ_{r sees g} x_r ≥ 1.
    ``x_cost`` (R,) the binary columns' cost; ``outside`` (R,) bool or None (then at least one
    such row is chosen); ``warm`` row indices of a feasible start or None; ``cutoff``: the
    objective must be at most this (a row over every costed column; "infeasible" then means no
    solution reaches it) or None. Returns (status,
    chosen row indices or None, objective of the chosen set, lower bound)."""
    highspy, h = _highs(time_limit)
    r = len(x_cost)
    inf = highspy.kHighsInf
    costs, lo, hi = [np.asarray(x_cost, np.float64)], [], []
    e_rows, e_cols, e_vals = [], [], []
    n_rows, n_cols = 0, r
    for seen, cost in blocks:
        g = seen.shape[1]
        if g == 0:
            continue
        gi, vi = np.nonzero(seen.T)
        if cost is None:
            e_rows.append(n_rows + gi)
            e_cols.append(vi)
            e_vals.append(np.ones(len(vi)))
            lo.append(np.ones(g))
            hi.append(np.full(g, inf))
        else:
            e_rows += [n_rows + gi, n_rows + np.arange(g)]
            e_cols += [vi, n_cols + np.arange(g)]
            e_vals += [-np.ones(len(vi)), np.ones(g)]
            costs.append(np.asarray(cost, np.float64))
            lo.append(np.full(g, -inf))
            hi.append(np.zeros(g))
            n_cols += g
        n_rows += g
    e_rows.append(np.full(r, n_rows))
    e_cols.append(np.arange(r))
    e_vals.append(np.ones(r))
    lo.append(np.array([float(n)]))
    hi.append(np.array([float(n)]))
    n_rows += 1
    if outside is not None:
        out = np.flatnonzero(outside)
        e_rows.append(np.full(len(out), n_rows))
        e_cols.append(out)
        e_vals.append(np.ones(len(out)))
        lo.append(np.array([1.0]))
        hi.append(np.array([inf]))
        n_rows += 1
    if cutoff is not None:
        cost_all = np.concatenate(costs)
        live = np.flatnonzero(cost_all)
        e_rows.append(np.full(len(live), n_rows))
        e_cols.append(live)
        e_vals.append(cost_all[live])
        lo.append(np.array([-inf]))
        hi.append(np.array([float(cutoff)]))
        n_rows += 1
    rows_a, cols_a, vals_a = np.concatenate(e_rows), np.concatenate(e_cols), np.concatenate(e_vals)
    order = np.lexsort((cols_a, rows_a))
    rows_a, cols_a, vals_a = rows_a[order], cols_a[order], vals_a[order]
    start = np.zeros(n_rows + 1, np.int64)
    np.cumsum(np.bincount(rows_a, minlength=n_rows), out=start[1:])
    integrality = np.zeros(n_cols, np.int32)
    integrality[:r] = int(highspy.HighsVarType.kInteger)
    status = h.passModel(n_cols, n_rows, len(vals_a), int(highspy.MatrixFormat.kRowwise),
                         int(highspy.ObjSense.kMinimize), 0.0, np.concatenate(costs), np.zeros(n_cols),
                         np.ones(n_cols), np.concatenate(lo), np.concatenate(hi), start.astype(np.int32),
                         cols_a.astype(np.int32), vals_a, integrality)
    if status == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the sensor-set programme")
    if warm is not None and len(warm) == n:
        x = np.zeros(n_cols)
        x[list(warm)] = 1.0
        col = r
        for seen, cost in blocks:
            if seen.shape[1] == 0 or cost is None:
                continue
            x[col:col + seen.shape[1]] = seen[list(warm)].any(axis=0)
            col += seen.shape[1]
        h.setSolution(n_cols, np.arange(n_cols, dtype=np.int32), x)
    box = []
    _watch(h, tick, box)
    h.run()
    if box:
        raise box[0]
    ms = h.getModelStatus()
    if ms == highspy.HighsModelStatus.kInfeasible:
        return "infeasible", None, math.inf, math.inf
    info = h.getInfo()
    sol = np.asarray(h.getSolution().col_value, np.float64)
    chosen = tuple(int(i) for i in np.flatnonzero(sol[:r] > 0.5)) if len(sol) >= r else None
    if chosen is not None and len(chosen) != n:
        chosen = None
    obj = float(info.objective_function_value) if chosen is not None else math.inf
    kind = "optimal" if ms == highspy.HighsModelStatus.kOptimal else \
        ("time limit" if ms == highspy.HighsModelStatus.kTimeLimit else h.modelStatusToString(ms))
    bound = float(info.mip_dual_bound)
    if not math.isfinite(bound):
        bound = -math.inf
    return kind, chosen, obj, bound


def exact_cost(inp, rows) -> float:
    """J (eq. 20) of a set of valid-pose rows, from ``hv`` and ``fa_union``."""
    rows = [int(r) for r in rows]
    covered = np.any(inp.hv[rows], axis=0)
    return inp.cost(float(inp.bit_weight[~covered].sum()), float(inp.fa_union(rows)))


class Signatures:
    """Poses grouped by their human signature (identical rows of ``seen``), each group with the
    groups whose signature is a strict superset of its own."""

    def __init__(self, seen: np.ndarray, tick=None):
        v, g = seen.shape
        sig = np.packbits(seen, axis=1) if g else np.zeros((v, 1), np.uint8)
        _, first, inverse = np.unique(sig, axis=0, return_index=True, return_inverse=True)
        self.of = inverse.reshape(-1)
        gseen = seen[first]
        u = len(first)
        self.count = gseen.sum(axis=1)
        words = _words(gseen)
        bit_g, grp = np.nonzero(gseen.T)                       # groups per bit, by bit
        starts = np.zeros(g + 1, np.int64)
        np.cumsum(np.bincount(bit_g, minlength=g), out=starts[1:])
        per_bit = np.diff(starts)
        anyone = np.flatnonzero(self.count > 0)
        self.supersets = []
        for k in range(u):
            if tick is not None and k % 512 == 0:
                tick()
            bits = np.flatnonzero(gseen[k])
            if len(bits):
                rare = bits[np.argmin(per_bit[bits])]
                cand = grp[starts[rare]:starts[rare + 1]]
            else:
                cand = anyone
            cand = cand[self.count[cand] > self.count[k]]
            if len(cand):
                cand = cand[np.all((words[k] & ~words[cand]) == 0, axis=1)]
            self.supersets.append(cand)
        self.groups = u


def _words(seen: np.ndarray) -> np.ndarray:
    """Bool rows (R, G) as uint64 words (R, ceil(G/64))."""
    r, g = seen.shape
    pad = np.zeros((r, max(1, (g + 63) // 64) * 64), bool)
    pad[:, :g] = seen
    return np.packbits(pad, axis=1, bitorder="little").view(np.uint64).reshape(r, -1)


def dominated(sigs: Signatures, fa: np.ndarray, free: np.ndarray, n: int) -> np.ndarray:
    """Bool (V,): poses of ``free`` with at least ``n`` dominators in ``free`` — poses w ≠ v
    whose human signature is a strict superset of v's with FA(w) ≥ FA(v), or the same signature
    with (FA, −row) larger. Every such pose has n dominators that are not dominated themselves
    (the relation is a strict order), so in any set of n that holds it one of them is missing
    and replaces it: no fewer human bits seen, no less summed FA."""
    v = len(fa)
    order = np.lexsort((np.arange(v), -fa, sigs.of))
    o = order[free[order]]
    out = np.zeros(v, bool)
    if len(o) == 0:
        return out
    g = sigs.of[o]
    firsts = np.r_[0, np.flatnonzero(np.diff(g)) + 1]
    rank = np.arange(len(o)) - np.repeat(firsts, np.diff(np.r_[firsts, len(o)]))
    out[o[rank >= n]] = True
    top = np.full((sigs.groups, n), -np.inf)
    head = rank < n
    top[g[head], rank[head]] = fa[o[head]]
    for k in np.unique(g):
        sup = sigs.supersets[k]
        if not len(sup):
            continue
        vals = top[sup].ravel()
        vals = vals[np.isfinite(vals)]
        if len(vals) == 0:
            continue
        for r in range(n):
            x = top[k, r]
            if not np.isfinite(x):
                break
            if (vals >= x).sum() >= n - r:
                out[o[firsts[np.searchsorted(g[firsts], k)] + r]] = True
    return out


def _combinations(m: int, n: int, chunk: int = 50_000):
    """Every n-subset of range(m) as int arrays (chunk, n), in lexicographic order."""
    import itertools

    it = itertools.combinations(range(m), n)
    while True:
        block = np.fromiter(itertools.chain.from_iterable(itertools.islice(it, chunk)), np.int64)
        if len(block) == 0:
            return
        yield block.reshape(-1, n)


#: Most n-sets :func:`best_within` enumerates before the exact programme over C is used instead.
ENUMERATE_LIMIT = 2_000_000


def best_within(inp, rows, n: int, best_j: float, store: dict, tick) -> tuple:
    """The least J over the n-subsets of ``rows`` by enumeration: a set is scored exactly only
    when its bound (exact HS, FA at most the sum of its poses' FAs) is below the best J known.
    Returns (best rows or None, its J; None when no set beat ``best_j``) — the least J over
    these subsets is min(that J, ``best_j``)."""
    rows = np.asarray(sorted(rows), np.int64)
    hs_seen, hs_w, hs_none, _ = merge_columns(inp.hv[rows], inp.bit_weight)
    fa_seen, fa_w, fa_every = _fa_columns(inp, rows, store)
    fa = np.asarray(inp.fa, np.float64)[rows]
    a, b = inp.w_hs / inp.norm, inp.w_fa / inp.norm
    found, found_j = None, math.inf
    for block in _combinations(len(rows), n):
        tick()
        covered = np.zeros((len(block), hs_seen.shape[1]), bool)
        for k in range(n):
            covered |= hs_seen[block[:, k]]
        hs = hs_none + (~covered).astype(np.float64) @ hs_w
        bound = a * hs - b * (fa[block].sum(axis=1))
        for i in np.flatnonzero(bound < min(best_j, found_j)):
            if bound[i] >= min(best_j, found_j):
                continue
            union = fa_every + float(fa_w[np.any(fa_seen[block[i]], axis=0)].sum())
            j = a * hs[i] - b * union
            if j < min(best_j, found_j):
                found, found_j = tuple(int(rows[x]) for x in block[i]), j
    return found, found_j


@dataclass(frozen=True, eq=False)
class Prepared:
    """What every count's programme shares: the human bits merged into groups (``seen`` (V, G),
    ``weights``, ``hidden`` the KSDF no pose sees) and the poses' :class:`Signatures`."""

    seen: np.ndarray
    weights: np.ndarray
    hidden: float
    signatures: Signatures


def prepare(inp, tick=None) -> Prepared:
    seen, weights, hidden, _ = merge_columns(inp.hv, inp.bit_weight)
    return Prepared(seen, weights, hidden, Signatures(seen, tick))


def cover_wins(inp, n: int) -> bool:
    """Whether eq. 20's weights make every full cover beat every set that shadows a coverable
    human cell: w_HS · (least coverable cell KSDF) > w_FA · (the n largest single FAs)."""
    coverable = inp.hv.any(axis=0) if len(inp.hv) else np.zeros(inp.hv.shape[1], bool)
    if not coverable.any():
        return True
    top = float(np.sort(np.asarray(inp.fa, np.float64))[::-1][:n].sum())
    return inp.w_hs * float(inp.bit_weight[coverable].min()) > inp.w_fa * top


def cover_exists(inp, n: int, seconds: float = 60.0, tick=None, prepared=None):
    """Whether some n poses together see every human bit any pose sees: True, False, or None
    when HiGHS stopped first. Only signatures that no other pose's contains need be tried (a
    cover keeps covering when a pose is replaced by one that sees more), one pose each."""
    prepared = prepared or prepare(inp, tick)
    sigs = prepared.signatures
    if prepared.seen.shape[1] == 0:
        return True
    maximal = np.flatnonzero([len(sup) == 0 for sup in sigs.supersets])
    if len(maximal) <= n:
        return True                               # all of them together see every coverable bit
    _, first = np.unique(sigs.of, return_index=True)
    rows = first[maximal]
    kind, _, _, _ = _run(n, [(prepared.seen[rows], None)], np.zeros(len(rows)), None, seconds, None,
                         tick or (lambda: None))
    return True if kind == "optimal" else (False if kind == "infeasible" else None)


def _gains(seen: np.ndarray, weights: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """seen (V, G) bool @ weights (G,), in row chunks (no float copy of the whole matrix)."""
    out = np.empty(len(seen))
    w = weights.astype(np.float32)
    for a in range(0, len(seen), chunk):
        out[a:a + chunk] = seen[a:a + chunk].astype(np.float32) @ w
    return out


def improve(inp, rows, prepared, tick=None, rounds: int = 50) -> tuple:
    """Best-improvement swaps from ``rows`` on the surrogate's objective (human KSDF seen, then
    the summed FA): a better incumbent makes the programmes' cut-off and pose filter tighter.
    Deterministic (ties to the lowest row)."""
    seen, gw = prepared.seen, prepared.weights
    rows = [int(r) for r in rows]
    if seen.shape[1] == 0 or len(rows) == 0:
        return tuple(sorted(rows))
    fa = np.asarray(inp.fa, np.float64)
    ratio = inp.w_hs / inp.w_fa if inp.w_fa > 0 else math.inf
    v = len(fa)

    def value(covered, fa_sum):
        return (float(gw[covered].sum()) * ratio + fa_sum) if math.isfinite(ratio) else float(gw[covered].sum())

    cur = value(seen[rows].any(axis=0), float(fa[rows].sum()))
    for _ in range(rounds):
        if tick is not None:
            tick()
        best = (cur, None, None)
        for i in range(len(rows)):
            rest = rows[:i] + rows[i + 1:]
            covered = seen[rest].any(axis=0) if rest else np.zeros(seen.shape[1], bool)
            gain = _gains(seen, np.where(covered, 0.0, gw))
            base = float(gw[covered].sum())
            score = (base + gain) * ratio + float(fa[rest].sum()) + fa if math.isfinite(ratio) else base + gain
            score[rest + [rows[i]]] = -np.inf
            q = int(np.lexsort((np.arange(v), -score))[0])
            # the float32 gain only proposes: the swap is scored again exactly
            new = rest + [q]
            val = value(seen[new].any(axis=0), float(fa[new].sum()))
            if val > best[0] * (1 + 1e-12) + 1e-9:
                best = (val, i, q)
        if best[1] is None:
            break
        cur = best[0]
        rows[best[1]] = best[2]
    return tuple(sorted(rows))


def _pair_filter(keep, seen, gw, w_pose, fa, fa_others, n, cover, off, best_j, inp, tick, passes: int = 3,
                 chunk: int = 1024):
    """Drop from ``keep`` the poses in no set of kept poses whose surrogate beats ``best_j``:
    with v, the other n − 1 poses see at most the sum of their n − 1 largest gains over what
    v sees (W(u ∖ v), among the kept), so HS(S) ≥ total − W(v) − that sum. Covering, a pose
    whose W(v) plus that sum misses some group is in no cover. Repeated while it drops many."""
    total = float(gw.sum())
    for _ in range(passes):
        rows = np.flatnonzero(keep)
        if len(rows) <= n:
            return keep
        sub = seen[rows].astype(np.float32)
        weighted = sub * gw.astype(np.float32)
        w_sub = w_pose[rows]
        best_others = np.empty(len(rows))
        for a in range(0, len(rows), chunk):
            tick()
            inter = weighted[a:a + chunk] @ sub.T                     # W(v ∩ u)
            gain = w_sub[None, :] - inter                              # W(u ∖ v)
            gain[np.arange(gain.shape[0]), np.arange(a, a + gain.shape[0])] = -np.inf
            k = n - 1
            part = -np.partition(-gain, k - 1, axis=1)[:, :k]
            best_others[a:a + chunk] = part.sum(axis=1)
        # float32 sums: a margin of 1e-5 of the total keeps the filter on the safe side
        most = w_sub + best_others + 1e-5 * max(1.0, total)
        if cover:
            drop = most < total
        else:
            least = off - (inp.w_hs * np.minimum(most, total) + inp.w_fa * (fa[rows] + fa_others[rows])) / inp.norm
            drop = least >= best_j
        if not drop.any():
            return keep
        keep = keep.copy()
        keep[rows[drop]] = False
        if drop.sum() < 0.1 * len(rows):
            return keep
    return keep


def solve(inp, n: int, incumbent=None, seconds: float = 120.0, tick=None,
          memory_limit_bytes: float = 2e9, covers: bool | None = None, prepared=None,
          fewer_bound: float | None = None) -> Outcome:
    """The n-set of least J over every valid pose (module docstring). ``incumbent``: a tuple of
    n rows (the greedy set) or None; ``seconds``: the time limit of the whole search; ``tick()``
    is called between and inside the solves (it may raise Cancelled); ``covers``: False when it
    is known that no n-set sees every coverable human bit (:func:`cover_exists`), else None;
    ``prepared``: :func:`prepare`'s result for ``inp`` (made here when None);
    ``fewer_bound``: a lower bound on J over every (n − 1)-set (the previous count's proven
    optimum) or None — it bounds the human KSDF n − 1 poses can see, which sharpens the pose
    filter. Needs ``inp.fa_set``."""
    t0 = time.perf_counter()
    tick = tick or (lambda: None)
    v = len(inp.hv)
    if n < 1 or n > v:
        raise CellError(f"sensor search: {n} sensors but {v} valid poses")
    if inp.fa_set is None:
        raise CellError("sensor search: the programme needs each pose's free cells (SearchInput.fa_set)")
    # J·scale is what HiGHS minimises: free-area coefficients become KSDF sums
    scale = inp.norm / inp.w_fa if inp.w_fa > 0 else inp.norm / inp.w_hs
    c_hs, c_fa = inp.w_hs * scale / inp.norm, inp.w_fa * scale / inp.norm
    tick()
    prepared = prepared or prepare(inp, tick)
    seen_h, gw, hidden_w, sigs = prepared.seen, prepared.weights, prepared.hidden, prepared.signatures
    fa = np.asarray(inp.fa, np.float64)
    fa_desc = np.sort(fa)[::-1]
    top_fa = float(fa_desc[:n].sum())
    # eq. 20's order: a set shadowing a coverable group loses w_HS·(least group KSDF), more than
    # the free area of any n poses; then, if a full cover exists, the optimum is one
    cover = covers is not False and seen_h.shape[1] > 0 and c_hs * float(gw.min()) > c_fa * top_fa
    off_cover = inp.w_hs * hidden_w / inp.norm
    off_all = inp.w_hs * (hidden_w + float(gw.sum())) / inp.norm

    def tolerance():
        # the varying part of J that the proof's tolerance is relative to
        return GAP * max(1.0, c_fa * top_fa + (0.0 if cover else c_hs * float(gw.sum()))) / scale

    # the n − 1 largest FAs of the other poses, per pose (for the FA filter)
    by_fa = np.lexsort((np.arange(v), -fa))
    fa_rank = np.empty(v, np.int64)
    fa_rank[by_fa] = np.arange(v)
    top_m1 = float(fa_desc[:n - 1].sum())
    others_top = np.where(fa_rank < n - 1, top_fa - fa, top_m1)
    # likewise the human weight a pose sees alone and the n − 1 largest of the others'
    w_pose = seen_h.astype(np.float64) @ gw if seen_h.shape[1] else np.zeros(v)
    w_desc = np.sort(w_pose)[::-1]
    w_rank = np.empty(v, np.int64)
    w_rank[np.lexsort((np.arange(v), -w_pose))] = np.arange(v)
    w_others = np.where(w_rank < n - 1, float(w_desc[:n].sum()) - w_pose, float(w_desc[:n - 1].sum()))
    if fewer_bound is not None and n > 1 and inp.w_hs > 0 and math.isfinite(fewer_bound):
        # J(S') ≥ fewer_bound and FA ≥ 0 give HS(S') ≥ fewer_bound·norm / w_HS for n − 1 poses
        most = hidden_w + float(gw.sum()) - fewer_bound * inp.norm / inp.w_hs
        w_others = np.minimum(w_others, max(0.0, most))
    store = {}
    last_size = [0]

    def surrogate(cands, best_j, time_left):
        """The surrogate over every pose (``cands`` None) or over the sets holding a pose outside
        ``cands``, with the objective cut off at ``best_j``: "infeasible" when no such set can
        reach it."""
        in_c = np.zeros(v, bool)
        if cands:
            in_c[list(cands)] = True
        keep = ~dominated(sigs, fa, ~in_c, n)
        if math.isfinite(best_j):
            # no set holding such a pose can beat best_j: its surrogate is at least this
            if cover:
                least = off_cover - inp.w_fa * (fa + others_top) / inp.norm
            else:
                least = off_all - (inp.w_hs * (w_pose + w_others) + inp.w_fa * (fa + others_top)) / inp.norm
            keep &= least < best_j
            if n > 1:
                keep = _pair_filter(keep, seen_h, gw, w_pose, fa, others_top, n, cover,
                                    off_cover if cover else off_all, best_j, inp, tick)
        rows = np.flatnonzero(keep)
        last_size[0] = len(rows)
        if len(rows) < n or (cands and not (~in_c[rows]).any()):
            return rows, ("infeasible", None, math.inf, math.inf)
        block = (seen_h[rows], None if cover else -c_hs * gw)
        off = off_cover if cover else off_all
        cutoff = (best_j - off) * scale if math.isfinite(best_j) else None
        res = _run(n, [block], -c_fa * fa[rows], None if not cands else ~in_c[rows], time_left, None, tick, cutoff)
        return rows, res

    def exact(cands, warm, time_left):
        """The best set within ``cands``: (status, rows or None, its J, a bound on J within
        ``cands``, entries of the programme or 0 when enumerated)."""
        if math.comb(len(cands), n) <= ENUMERATE_LIMIT:
            rows, j = best_within(inp, cands, n, best_j, store, tick)
            return "optimal", rows, j, min(j, best_j), 0
        rows = np.asarray(sorted(cands), np.int64)
        hs_seen, hs_w, hs_none, _ = merge_columns(inp.hv[rows], inp.bit_weight)
        fa_seen, fa_w, fa_every = _fa_columns(inp, rows, store)
        keep = undominated([hs_seen, fa_seen], n)
        rows, hs_seen, fa_seen = rows[keep], hs_seen[keep], fa_seen[keep]
        entries = int(hs_seen.sum() + fa_seen.sum()) + 2 * len(rows)
        if entries > MAX_ENTRIES or entries * BYTES_PER_ENTRY > memory_limit_bytes:
            return "too large", None, math.inf, -math.inf, entries
        fa_block = (fa_seen, -c_fa * fa_w)
        w = None
        if warm is not None and set(warm) <= set(rows.tolist()):
            w = [int(np.searchsorted(rows, r)) for r in warm]
        for as_cover in ((True, False) if cover and hs_none <= hidden_w else (False,)):
            hs_block = (hs_seen, None if as_cover else -c_hs * hs_w)
            offset = inp.w_hs * (hs_none + (0.0 if as_cover else float(hs_w.sum()))) / inp.norm \
                - inp.w_fa * fa_every / inp.norm
            kind, chosen, obj, bound = _run(n, [hs_block, fa_block], np.zeros(len(rows)), None, time_left,
                                            w, tick)
            if kind != "infeasible":
                break
        picked = None if chosen is None else tuple(int(rows[i]) for i in chosen)
        return kind, picked, offset + obj / scale, offset + bound / scale, entries

    def left():
        return seconds - (time.perf_counter() - t0)

    best_rows = tuple(sorted(int(r) for r in incumbent)) if incumbent else None
    best_j = exact_cost(inp, best_rows) if best_rows else math.inf

    def consider(rows):
        nonlocal best_rows, best_j
        rows = tuple(sorted(int(r) for r in rows))
        j = exact_cost(inp, rows)
        if j < best_j - 1e-15 * max(1.0, abs(best_j)) or best_rows is None:
            best_rows, best_j = rows, j

    def outcome(proven, lower, note, rounds, cands):
        return Outcome(best_rows, best_j, proven, lower, note, rounds, len(cands), last_size[0], v)

    def is_cover(rows):
        return rows is not None and not (np.any(inp.hv[list(rows)], axis=0) < np.any(inp.hv, axis=0)).any()

    def siblings(rows, cands, count):
        """Poses outside ``cands`` with a pose's signature: every one with the same FA too (its
        twin: a sensor turned 180° about its axis sees the same cells, so sets of twins score
        alike and the surrogate would find them one round each), and up to ``count`` more of
        the most FA — the sets the surrogate would try next differ from its set by such a swap."""
        out = set()
        for r in rows:
            same = np.flatnonzero(sigs.of == sigs.of[r])
            same = same[np.lexsort((same, -fa[same]))]
            out |= {int(x) for x in same[fa[same] == fa[r]] if int(x) not in cands}
            out |= {int(x) for x in same if int(x) not in cands and int(x) not in out}
        twins = {x for x in out if any(fa[x] == fa[r] and sigs.of[x] == sigs.of[r] for r in rows)}
        rest = sorted(out - twins, key=lambda x: (-fa[x], x))[:count * len(rows)]
        return twins | set(rest)

    if best_rows is not None:
        consider(improve(inp, best_rows, prepared, tick))

    def neighbours(rows, cands, most: int = 64):
        """Poses outside ``cands`` that, in place of one pose of ``rows``, make a set whose
        surrogate beats the best J (up to ``most``, best first): the near ties the surrogate
        would otherwise hand over one round each."""
        if rows is None or n < 2:
            return set()
        rows = list(rows)
        found = {}
        for i in range(len(rows)):
            rest = rows[:i] + rows[i + 1:]
            covered = seen_h[rest].any(axis=0)
            gain = _gains(seen_h, np.where(covered, 0.0, gw))
            seen_w = float(gw[covered].sum()) + gain
            if cover:
                least = np.where(seen_w >= float(gw.sum()) * (1 - 1e-9),
                                 off_cover - inp.w_fa * (float(fa[rest].sum()) + fa) / inp.norm, math.inf)
            else:
                least = off_all - (inp.w_hs * seen_w + inp.w_fa * (float(fa[rest].sum()) + fa)) / inp.norm
            least[rows] = math.inf
            for u in np.flatnonzero(least < best_j):
                if int(u) not in cands:
                    found[int(u)] = min(found.get(int(u), math.inf), float(least[u]))
        return set(sorted(found, key=lambda u: (found[u], u))[:most])
    lower = -math.inf
    cands = set(best_rows or ())
    if best_rows is None:
        # no incumbent: the surrogate over every pose gives a first set
        tick()
        rows_s, (kind, chosen, obj, bnd) = surrogate(None, best_j, left())
        if kind == "infeasible" and cover:
            cover = False             # no full cover exists: the human groups become z columns
            rows_s, (kind, chosen, obj, bnd) = surrogate(None, best_j, left())
        if chosen is None:
            raise CellError(f"sensor search: the programme found no set of {n} ({kind})")
        consider(rows_s[list(chosen)])
        cands |= set(best_rows)
        if kind != "optimal":
            return outcome(False, -math.inf, f"the bound over all {v} valid poses stopped ({kind})", 0, cands)
        lower = min((off_cover if cover else off_all) + bnd / scale, best_j)
        if best_j - lower <= tolerance():
            return outcome(True, lower, "", 0, cands)
    cands |= siblings(best_rows, cands, 2 * n) | neighbours(best_rows, cands)
    rounds, note = 0, ""
    while True:
        tick()
        if left() <= 0:
            note = f"time limit {seconds:g} s"
            break
        kind, picked, obj_c, bnd_c, entries = exact(cands, best_rows, left())
        rounds += 1
        if kind == "too large":
            note = (f"the exact programme over {len(cands)} candidate poses would have {entries:,} entries "
                    f"(about {entries * BYTES_PER_ENTRY / 1e9:.1f} GB in HiGHS), above its limit")
            break
        if picked is not None:
            consider(picked)
        if kind != "optimal":
            note = f"the programme over {len(cands)} candidate poses stopped ({kind})"
            break
        tick()
        if left() <= 0:
            note = f"time limit {seconds:g} s"
            break
        rows_o, (k_o, ch_o, obj_o, bnd_o) = surrogate(cands, best_j, left())
        if k_o == "infeasible" and cover and not is_cover(best_rows):
            # no cover outside C reaches best_j, and none within C (it would have won there): no
            # n-set is a full cover, the human groups become z columns
            cover, lower = False, -math.inf
            rows_o, (k_o, ch_o, obj_o, bnd_o) = surrogate(cands, best_j, left())
        off = off_cover if cover else off_all
        # every n-set uses only C (bound bnd_c) or a pose outside C (bound bnd_o; none reaches
        # best_j when infeasible)
        lower = max(lower, min(bnd_c, off + bnd_o / scale, best_j))
        if ch_o is not None:
            consider(rows_o[list(ch_o)])
            lower = min(lower, best_j)
        if best_j - lower <= tolerance():
            return outcome(True, lower, "", rounds, cands)
        if k_o != "optimal" or ch_o is None:
            note = f"the bound over poses outside the {len(cands)} candidates stopped ({k_o})"
            break
        new = {int(rows_o[i]) for i in ch_o} - cands
        if not new:
            note = "the surrogate repeated a candidate set"
            break
        cands |= new | siblings(sorted(new), cands | new, 2 * n)
        cands |= neighbours(best_rows, cands)
    return outcome(False, lower, note, rounds, cands)
