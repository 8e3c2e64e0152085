"""Choosing the sensor set: cost J(s) (eq. 20 of Stähr et al. 2014) and the search for the
smallest set that sees the whole human in every configuration (section 5).

    J(s) = 1/(|P_rh| N) Σ_j Σ_i [w_HS HS_{s,j}(C_i) − w_FA FA_{s,j}(C_i)] KSDF_j(C_i)

The weights must make the free area a secondary criterion (w_HS ≫ w_FA): :func:`check_weights`
requires w_HS · min KSDF(human cell) > w_FA · max_j Σ_i KSDF_j(C_i), so removing one shadowed
human cell always outweighs any change of free area (the paper states w_HS/w_FA > Σ KSDF, the
same thing when every human cell's KSDF is at least 1).

The search (the paper enumerates every n-subset of P_valid, eq. 22):

- :func:`exhaustive` enumerates all n-subsets when there are few — proven optimal.
- :func:`greedy` adds the sensor that lowers J most, re-scoring exactly: candidates are tried in
  the order of an upper bound on their decrease (their exact HS gain plus their whole FA, which
  bounds the FA they add), until the best exact decrease beats the next bound.
- :func:`pair_cover` finds the best pair with |HS_s| = 0 everywhere by a threshold search over
  the sensors' free areas (a pair's FA is at most the sum of its sensors').
- :func:`full_cover` finds the best set of n sensors with |HS_s| = 0 everywhere by branching on
  the human cell the fewest candidates see (every cover contains one of them), then maximises
  the free area best-first over the covers (a cover's FA is at most the sum of its sensors');
  proven optimal when it finishes inside its limits.
- :func:`best_partial` is branch and bound on J when no n-set sees everything (a hidden human):
  the bound is the HS left minus the k largest HS gains, minus the FA already held plus the k
  largest single-sensor FAs.
- :func:`plan_sensors` raises n until |HS_s| = 0 in every configuration, or until another
  sensor no longer lowers |HS_s| (the paper's pillar case), and says which happened. Its
  ``method`` "auto" (the default) scores every pose for one sensor, keeps the pair and cover
  searches for counts where a full cover exists and wins, and otherwise solves the integer
  programmes of :mod:`camplace.mobile.programme` (HiGHS) — the hand-written branch and bound
  ran into its limits on multi-configuration scenes; "hand" runs the searches above alone,
  kept to compare against.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import CellError


@dataclass(frozen=True, eq=False)
class SearchInput:
    """The valid poses' data: ``hv`` (V, H) bool human-cell bits seen; ``bit_weight`` (H,) their
    KSDF; ``fa`` (V,) KSDF-weighted FA of each pose alone (Σ over configurations); ``fa_union(list
    of rows) -> float`` the exact KSDF-weighted FA of a set; ``w_hs``, ``w_fa``; ``norm`` =
    |P_rh|·N (eq. 20). Optionally ``fa_set(row) -> (ids, weights)``: the pose's free cells as
    distinct integers below ``fa_size`` (configuration·N + cell) with their KSDF, which lets the
    pair search score a union as FA(a) + FA(b) − KSDF(FA(a) ∩ FA(b)) quickly."""

    hv: np.ndarray
    bit_weight: np.ndarray
    fa: np.ndarray
    fa_union: object
    w_hs: float
    w_fa: float
    norm: float
    fa_set: object = None
    fa_size: int = 0

    @property
    def total(self) -> float:
        return float(self.bit_weight.sum())

    def cost(self, hs_weight: float, fa_weight: float) -> float:
        """J (eq. 20) from the KSDF-weighted HS and FA sums."""
        return (self.w_hs * hs_weight - self.w_fa * fa_weight) / self.norm


@dataclass(frozen=True)
class SensorSet:
    """A set of valid-pose rows with its cost: ``hs_weight`` / ``fa_weight`` KSDF-weighted,
    ``hs_cells`` human cells left unseen (all configurations), ``proven`` whether no n-set has a
    lower J, ``method``, ``note`` (why not proven, if not) and ``seconds`` (the search of this
    count, wall clock; 0 where not timed)."""

    rows: tuple
    cost: float
    hs_weight: float
    fa_weight: float
    hs_cells: int
    proven: bool
    method: str
    note: str = ""
    seconds: float = 0.0


def check_weights(w_hs: float, w_fa: float, min_human_ksdf: float, max_total_ksdf: float) -> None:
    """CellError unless w_HS·min KSDF(human) > w_FA·max Σ KSDF (FA strictly secondary)."""
    if not (w_hs > 0 and w_fa >= 0 and math.isfinite(w_hs) and math.isfinite(w_fa)):
        raise CellError(f"sensors.w_hs = {w_hs:g}, sensors.w_fa = {w_fa:g}: need w_hs > 0 and w_fa >= 0")
    if w_fa > 0 and not w_hs * min_human_ksdf > w_fa * max_total_ksdf:
        need = w_fa * max_total_ksdf / max(min_human_ksdf, 1e-300)
        raise CellError(f"sensors.w_hs = {w_hs:g}: too small for w_fa = {w_fa:g}; the free area would outweigh a "
                        f"shadowed human cell (eq. 20 needs w_HS >> w_FA); use w_hs > {need:.4g} or leave it out "
                        f"(then it is chosen so)")


def default_w_hs(w_fa: float, min_human_ksdf: float, max_total_ksdf: float) -> float:
    """Ten times the smallest w_HS :func:`check_weights` accepts (1.0 when w_FA = 0)."""
    if w_fa == 0:
        return 1.0
    return 10.0 * w_fa * max_total_ksdf / max(min_human_ksdf, 1e-300)


def _no_tick() -> None:
    pass


class _Ticker:
    """``progress(stage, done, total)`` at most every 0.1 s, called from inside a search's loops
    so a front end can cancel a search that runs for its whole time limit (the callback raises
    :class:`camplace.errors.Cancelled`)."""

    def __init__(self, progress, stage: str, total: int):
        self.progress, self.stage, self.total = progress, stage, total
        self.done = 0
        self._last = time.perf_counter()

    def __call__(self) -> None:
        now = time.perf_counter()
        if now - self._last >= 0.1:
            self._last = now
            self.progress(self.stage, self.done, self.total)


def _gains(inp: SearchInput, covered: np.ndarray, rows=None) -> np.ndarray:
    unc = ~covered
    hv = inp.hv if rows is None else inp.hv[rows]
    if not unc.any():
        return np.zeros(len(hv))
    return hv[:, unc].astype(np.float64) @ inp.bit_weight[unc]


def _result(inp: SearchInput, rows, proven: bool, method: str, note: str = "") -> SensorSet:
    rows = tuple(sorted(int(r) for r in rows))
    covered = np.zeros(inp.hv.shape[1], bool)
    for r in rows:
        covered |= inp.hv[r]
    hs_w = float(inp.bit_weight[~covered].sum())
    fa_w = float(inp.fa_union(list(rows))) if rows else 0.0
    return SensorSet(rows, inp.cost(hs_w, fa_w), hs_w, fa_w, int((~covered).sum()), proven, method, note)


def exhaustive(inp: SearchInput, n: int, limit: int = 200_000, tick=_no_tick) -> SensorSet:
    """The minimum-J n-subset by enumerating every one (eq. 22's |S| sets); CellError when
    there are more than ``limit``. ``tick()`` is called as the enumeration goes (it may raise
    :class:`camplace.errors.Cancelled`)."""
    v = len(inp.hv)
    count = math.comb(v, n)
    if count > limit:
        raise CellError(f"exhaustive search: C({v}, {n}) = {count} sets exceed the limit of {limit}; "
                        "use the scalable search")
    if n > v or count == 0:
        raise CellError(f"exhaustive search: {n} sensors but only {v} valid poses")
    best, best_key = None, None
    weights = inp.bit_weight
    for i, combo in enumerate(itertools.combinations(range(v), n)):
        if i % 256 == 0:
            tick()
        covered = np.any(inp.hv[list(combo)], axis=0)
        hs_w = float(weights[~covered].sum())
        cost = inp.cost(hs_w, float(inp.fa_union(list(combo))))
        if best is None or cost < best_key - 1e-15 * max(1.0, abs(best_key)):
            best, best_key = combo, cost
    return _result(inp, best, True, "exhaustive")


def greedy(inp: SearchInput, n_max: int, eval_limit: int = 2_000, tick=_no_tick) -> list:
    """Greedy prefixes (list of :class:`SensorSet`, one per count 1..n_max) with exact re-scoring
    (``tick()`` between re-scorings)."""
    v, h = inp.hv.shape
    chosen, covered = [], np.zeros(h, bool)
    fa_now = 0.0
    out = []
    exact = True
    for _ in range(min(n_max, v)):
        gain = _gains(inp, covered)
        bound = inp.w_hs * gain + inp.w_fa * inp.fa
        bound[chosen] = -np.inf
        order = np.lexsort((np.arange(v), -bound))
        best, best_dec, best_fa, evals = None, -np.inf, fa_now, 0
        for q in order:
            if bound[q] == -np.inf or (best is not None and bound[q] <= best_dec):
                break
            tick()
            fa_new = float(inp.fa_union(chosen + [int(q)]))
            dec = inp.w_hs * gain[q] + inp.w_fa * (fa_new - fa_now)
            if dec > best_dec:
                best, best_dec, best_fa = int(q), dec, fa_new
            evals += 1
            if evals >= eval_limit:
                exact = False
                break
        if best is None:
            break
        chosen.append(best)
        covered |= inp.hv[best]
        fa_now = best_fa
        note = "" if exact else f"a step stopped re-scoring after {eval_limit} candidates"
        out.append(_result(inp, chosen, False, "greedy", note))
    return out


@dataclass
class _Limits:
    nodes: int
    seconds: float
    start: float = field(default_factory=time.perf_counter)
    used: int = 0
    hit: str = ""
    progress: object = _no_tick

    def tick(self) -> bool:
        self.progress()
        self.used += 1
        if self.used > self.nodes:
            self.hit = f"node limit {self.nodes}"
        elif time.perf_counter() - self.start > self.seconds:
            self.hit = f"time limit {self.seconds:g} s"
        return not self.hit


def uncoverable_bits(inp: SearchInput) -> np.ndarray:
    """Bool (H,): human-cell bits no valid pose sees (no set can ever see them)."""
    return ~np.any(inp.hv, axis=0) if len(inp.hv) else np.ones(inp.hv.shape[1], bool)


def full_cover(inp: SearchInput, n: int, node_limit: int = 200_000, eval_limit: int = 5_000,
               seconds: float = 60.0, max_covers: int = 20_000_000, tick=_no_tick):
    """The n-set with |HS_s| = 0 everywhere and the largest free area.

    Returns (SensorSet or None, complete: bool): None with complete=True proves no n-set sees
    every human cell; complete=False means a limit stopped the search first.
    """
    h = inp.hv.shape[1]
    if h == 0 or uncoverable_bits(inp).any():
        return None, True
    limits = _Limits(node_limit, seconds, progress=tick)
    covers = []            # arrays (m, n) of rows
    count = [0]

    def dfs(prefix, covered, depth):
        if not limits.tick():
            return
        unc = ~covered
        k = n - depth
        sub = inp.hv[:, unc]
        per = sub.sum(axis=1)
        if k == 1:
            q = np.flatnonzero(per == unc.sum())
            if len(q):
                covers.append(np.column_stack([np.repeat(np.array(prefix, np.int64)[None], len(q), axis=0), q])
                              if prefix else q[:, None])
                count[0] += len(q)
            return
        top = np.sort(per)[-k:].sum()
        if top < unc.sum():
            return                        # k sensors cannot see the |unc| cells left
        col = sub.sum(axis=0)
        rare = np.flatnonzero(unc)[int(np.argmin(col))]
        for q in np.flatnonzero(inp.hv[:, rare]):
            if count[0] > max_covers:
                limits.hit = limits.hit or f"more than {max_covers} covers"
                return
            dfs(prefix + [int(q)], covered | inp.hv[q], depth + 1)

    dfs([], np.zeros(h, bool), 0)
    complete = not limits.hit
    if not covers:
        return None, complete
    allc = np.sort(np.vstack(covers), axis=1)
    allc = allc[np.all(np.diff(allc, axis=1) > 0, axis=1)] if n > 1 else allc      # no repeated pose
    allc = np.unique(allc, axis=0)
    if len(allc) == 0:
        return None, complete
    bound = inp.fa[allc].sum(axis=1)
    order = np.lexsort((np.arange(len(allc)), -bound))
    best, best_fa, evals = None, -np.inf, 0
    proven = complete
    note = "" if complete else f"the cover search stopped at the {limits.hit}"
    for i in order:
        if bound[i] <= best_fa:
            break
        tick()
        fa_w = float(inp.fa_union(list(allc[i])))
        if fa_w > best_fa:
            best, best_fa = allc[i], fa_w
        evals += 1
        out_of_time = time.perf_counter() - limits.start > seconds
        if evals >= eval_limit or out_of_time:
            if evals < len(order) and bound[order[evals]] > best_fa:
                proven = False
                gap = inp.w_fa * (bound[order[evals]] - best_fa) / inp.norm
                why = f"the time limit {seconds:g} s" if out_of_time else f"{eval_limit} covers"
                note = (note + "; " if note else "") + f"free area re-scored until {why} (J within {gap:.3g})"
            break
    return _result(inp, best, proven, "cover branch and bound", note), complete


def _packed(hv: np.ndarray) -> np.ndarray:
    """Bool rows (V, H) as uint64 words (V, ceil(H/64))."""
    v, h = hv.shape
    words = (h + 63) // 64
    pad = np.zeros((v, words * 64), bool)
    pad[:, :h] = hv
    return np.packbits(pad, axis=1, bitorder="little").view(np.uint64).reshape(v, words)


def pair_cover(inp: SearchInput, eval_limit: int = 5_000, seconds: float = 60.0, tick=_no_tick):
    """The pair with |HS_s| = 0 everywhere and the largest free area, by a threshold search:
    first sensors a in decreasing FA, partners b that see every cell a misses, in decreasing FA,
    stopping as soon as FA(a) + FA(b) — an upper bound on their union — cannot beat the best
    union found. Returns (SensorSet or None, complete) like :func:`full_cover`."""
    v, h = inp.hv.shape
    if h == 0 or v < 2 or uncoverable_bits(inp).any():
        return None, True
    start = time.perf_counter()
    words = _packed(inp.hv)
    full = _packed(np.ones((1, h), bool))[0]
    order = np.lexsort((np.arange(v), -inp.fa))
    fa = inp.fa
    fa_max = float(fa[order[0]])
    best, best_fa, evals, stopped, bound_left = None, -np.inf, 0, "", 0.0
    for a in order:
        tick()
        bound_left = float(fa[a] + fa_max)
        if fa[a] + fa_max <= best_fa:
            break
        missing = full & ~words[a]
        ok = np.all((words & missing) == missing, axis=1) & (fa > best_fa - fa[a])
        ok[a] = False
        partners = np.flatnonzero(ok)
        mask_a = None
        if inp.fa_set is not None and len(partners):
            ids_a, w_a = inp.fa_set(int(a))
            mask_a = np.zeros(inp.fa_size, bool)
            mask_a[ids_a] = True
            exact_a = float(w_a.sum())
        for b in partners[np.lexsort((partners, -fa[partners]))]:
            if fa[a] + fa[b] <= best_fa:
                break
            tick()
            if mask_a is not None:
                ids_b, w_b = inp.fa_set(int(b))
                union = exact_a + float(w_b.sum()) - float(w_b[mask_a[ids_b]].sum())
            else:
                union = float(inp.fa_union([int(a), int(b)]))
            evals += 1
            if union > best_fa:
                best, best_fa = (int(a), int(b)), union
            if evals >= eval_limit:
                stopped = f"free area re-scored for {eval_limit} pairs"
                break
        if stopped or time.perf_counter() - start > seconds:
            stopped = stopped or f"time limit {seconds:g} s"
            break
    if best is None:
        return None, not stopped
    gap = inp.w_fa * max(0.0, bound_left - best_fa) / inp.norm
    note = "" if not stopped else f"the pair search stopped ({stopped}; J within {gap:.3g} of the optimum)"
    return _result(inp, best, not stopped, "pair threshold search", note), not stopped


def best_partial(inp: SearchInput, n: int, incumbent: SensorSet | None = None, node_limit: int = 100_000,
                 seconds: float = 60.0, tick=_no_tick) -> SensorSet:
    """Branch and bound on J over n-sets (for when no n-set sees every human cell); ``tick()``
    at every node."""
    v, h = inp.hv.shape
    n = min(n, v)
    g0 = _gains(inp, np.zeros(h, bool))
    order = np.lexsort((np.arange(v), -(inp.w_hs * g0 + inp.w_fa * inp.fa)))
    hv, fa = inp.hv[order], inp.fa[order]
    fa_sorted = np.sort(fa)[::-1]
    best_rows = list(incumbent.rows) if incumbent else None
    best_cost = incumbent.cost if incumbent else np.inf
    limits = _Limits(node_limit, seconds, progress=tick)
    total = inp.total

    def dfs(prefix, covered, fa_sum, last):
        nonlocal best_rows, best_cost
        depth = len(prefix)
        if depth == n:
            rows = [int(order[i]) for i in prefix]
            hs_w = float(inp.bit_weight[~covered].sum())
            cost = inp.cost(hs_w, float(inp.fa_union(rows)))
            if cost < best_cost:
                best_rows, best_cost = rows, cost
            return
        if not limits.tick():
            return
        k = n - depth
        unc_w = total - float(inp.bit_weight[covered].sum())
        rest = np.arange(last + 1, v)
        if len(rest) < k:
            return
        gains = hv[rest][:, ~covered].astype(np.float64) @ inp.bit_weight[~covered]
        top_g = np.sort(gains)[::-1]
        fa_top = fa_sorted[:k - 1].sum()
        for pos in np.lexsort((rest, -(inp.w_hs * gains + inp.w_fa * fa[rest]))):
            i = rest[pos]
            others = top_g[:k - 1].sum()
            lb = inp.cost(max(0.0, unc_w - gains[pos] - others), fa_sum + fa[i] + fa_top)
            if lb >= best_cost:
                continue
            dfs(prefix + [int(i)], covered | hv[i], fa_sum + fa[i], int(i))
            if limits.hit:
                return

    dfs([], np.zeros(h, bool), 0.0, -1)
    note = "" if not limits.hit else f"stopped at the {limits.hit}"
    if best_rows is None:
        raise CellError("sensor search: no valid pose; the human is seen from no candidate pose")
    return _result(inp, best_rows, not limits.hit, "branch and bound", note)


@dataclass(frozen=True)
class SearchResult:
    """Per count n = 1..: the best set found (``per_count``) and the greedy prefixes; ``chosen``
    the answer; ``stop`` why the count stopped rising; ``full_visibility`` whether the answer
    sees every human cell in every configuration."""

    per_count: tuple
    greedy: tuple
    chosen: SensorSet
    stop: str
    full_visibility: bool


def every_pose(inp: SearchInput) -> SensorSet:
    """The single pose of least J, every pose scored from its HS bits and FA (exact: a set of
    one has FA(S) = FA(v)); ties go to the lowest row."""
    hs_w = inp.total - inp.hv.astype(np.float64) @ inp.bit_weight
    cost = (inp.w_hs * hs_w - inp.w_fa * np.asarray(inp.fa, np.float64)) / inp.norm
    best = int(np.lexsort((np.arange(len(cost)), cost))[0])
    return _result(inp, (best,), True, "every pose scored")


def programme_set(inp: SearchInput, n: int, incumbent: SensorSet | None, seconds: float, tick=_no_tick,
                  covers=None, prepared=None, fewer: SensorSet | None = None) -> SensorSet:
    """The n-set of least J from the integer programmes of :mod:`camplace.mobile.programme`
    (needs ``inp.fa_set``); not proven when a limit stopped them, with the gap to their bound."""
    from .programme import solve

    # the previous count's optimum bounds J of every (n − 1)-set (a hair below: its J is a float sum)
    fewer_bound = fewer.cost - 1e-9 * max(1.0, abs(fewer.cost)) if fewer is not None and fewer.proven else None
    out = solve(inp, n, incumbent.rows if incumbent is not None else None, seconds, tick, covers=covers,
                prepared=prepared, fewer_bound=fewer_bound)
    if out.rows is None:
        raise CellError("sensor search: the programme found no set")
    note = ""
    if not out.proven:
        gap = out.cost - out.bound
        note = f"the programme stopped: {out.note} (J within {gap:.3g} of the optimum)" if math.isfinite(gap) \
            else f"the programme stopped: {out.note}"
    best = _result(inp, out.rows, out.proven, "integer programme", note)
    return best


def auto_set(inp: SearchInput, n: int, incumbent: SensorSet | None, hidden: np.ndarray, seconds: float,
             node_limit: int, eval_limit: int, tick, prepared, fewer: SensorSet | None = None) -> SensorSet:
    """One count of :func:`plan_sensors`' "auto" method. When some n-set sees every coverable
    human bit and eq. 20's weights make such a cover win, the optimum is the cover of most free
    area, and the hand-written cover searches find it faster than the programme: the free area
    is all that is left to decide, and the surrogate's summed FA is a weak bound on a union
    (scenario 1's pair: the pair search proves it, the programme alternation had not after
    146 rounds in 120 s; docs/mobile_manipulator.md). Otherwise the programme, told when no
    cover exists. ``prepared()`` gives the programmes' shared preparation, made on first use."""
    from . import programme

    t0 = time.perf_counter()
    # greedy's set seeing every cell settles it without a programme; ``prepared()`` is made once
    covers = True if incumbent is not None and incumbent.hs_cells == 0 else \
        programme.cover_exists(inp, n, seconds, tick, prepared())
    if covers and not hidden.any() and programme.cover_wins(inp, n):
        if n == 2:
            found, complete = pair_cover(inp, eval_limit, seconds, tick)
        else:
            found, complete = full_cover(inp, n, node_limit, eval_limit, seconds, tick=tick)
        if found is not None:
            return found
    left = max(0.0, seconds - (time.perf_counter() - t0))
    return programme_set(inp, n, incumbent, left, tick, covers=False if covers is False else None,
                         prepared=prepared(), fewer=fewer)


#: Sensor-search methods of :func:`plan_sensors`.
METHODS = ("auto", "hand")


def plan_sensors(inp: SearchInput, max_sensors: int, exhaustive_limit: int = 20_000, node_limit: int = 200_000,
                 eval_limit: int = 200_000, seconds: float = 120.0, progress=None, method: str = "auto") -> SearchResult:
    """Raise the sensor count from 1 until |HS_s| = 0 in every configuration (section 5), at
    most ``max_sensors``; stop earlier when one more sensor leaves as much of the human
    shadowed as before, and then answer with the previous count's set.

    ``method`` "auto": n-sets by enumeration when there are at most ``exhaustive_limit``, else
    one sensor by scoring every pose and more by :func:`auto_set` (the cover searches where a
    full cover wins, else the integer programme; the hand-written searches when ``inp`` has
    no ``fa_set``). "hand": the hand-written searches only (pair threshold search, cover and J
    branch and bound), as before the programme — kept to compare against. ``seconds`` limits
    each count's search."""
    if method not in METHODS:
        raise CellError(f"sensor search: method {method!r}; one of {', '.join(METHODS)}")
    v = len(inp.hv)
    if v == 0:
        raise CellError("sensors: no candidate pose sees the human in any configuration (P_valid is empty); "
                        "add mount links or positions that face the human")
    from ..progress import report

    report(progress, "sensor search", 0, max_sensors)
    tick = _Ticker(progress, "sensor search", max_sensors) if progress is not None else _no_tick
    greedy_sets = greedy(inp, max_sensors, min(eval_limit, 2_000), tick)
    hidden = uncoverable_bits(inp)
    per_count = []
    stop = ""
    shared = []

    def prepared():
        """The programmes' shared preparation (human groups, signatures), made on first use."""
        if not shared:
            from .programme import prepare

            shared.append(prepare(inp, tick))
        return shared[0]

    for n in range(1, min(max_sensors, v) + 1):
        report(progress, "sensor search", n - 1, max_sensors)
        if progress is not None:
            tick.done = n - 1
        inc = greedy_sets[n - 1] if n - 1 < len(greedy_sets) else None
        t_count = time.perf_counter()
        if math.comb(v, n) <= exhaustive_limit:
            best = exhaustive(inp, n, exhaustive_limit, tick)
        elif method == "auto" and n == 1:
            best = every_pose(inp)
        elif method == "auto" and inp.fa_set is not None:
            best = auto_set(inp, n, inc, hidden, seconds, node_limit, eval_limit, tick, prepared,
                            per_count[-1] if per_count else None)
        else:
            if hidden.any():
                found, complete = None, True
            elif n == 2:
                found, complete = pair_cover(inp, eval_limit, seconds, tick)
            else:
                found, complete = full_cover(inp, n, node_limit, eval_limit, seconds, tick=tick)
            if found is not None:
                best = found
            else:
                best = best_partial(inp, n, inc, node_limit, seconds, tick)
                if not complete:
                    best = SensorSet(best.rows, best.cost, best.hs_weight, best.fa_weight, best.hs_cells, False,
                                     best.method, (best.note + "; " if best.note else "") +
                                     "the search for a full cover stopped at a limit")
        if inc is not None and inc.cost < best.cost:
            best = SensorSet(inc.rows, inc.cost, inc.hs_weight, inc.fa_weight, inc.hs_cells, False, "greedy",
                             "greedy beat the limited search")
        best = replace(best, seconds=time.perf_counter() - t_count)
        per_count.append(best)
        if best.hs_cells == 0:
            stop = f"full human visibility with {n} sensor{'s' if n > 1 else ''}"
            break
        if n > 1 and best.hs_cells >= per_count[-2].hs_cells and best.hs_weight >= per_count[-2].hs_weight - 1e-12:
            stop = (f"no set reaches full visibility: a sensor more ({n}) leaves as much of the human shadowed "
                    f"({best.hs_cells} cells) as {n - 1}")
            per_count.pop()
            break
    else:
        n_last = per_count[-1]
        if hidden.any():
            stop = (f"no set reaches full visibility: {int(hidden.sum())} human cells are seen from no candidate pose "
                    f"(best with {len(per_count)} sensors leaves {n_last.hs_cells})")
        else:
            stop = f"sensor limit {max_sensors} reached with {n_last.hs_cells} human cells still shadowed"
    report(progress, "sensor search", max_sensors, max_sensors)
    chosen = per_count[-1]
    if hidden.any() and not stop.startswith("no set"):
        stop = f"no set reaches full visibility ({int(hidden.sum())} human cells are seen from no candidate pose); " + stop
    return SearchResult(tuple(per_count), tuple(greedy_sets), chosen, stop, chosen.hs_cells == 0)
