"""Writes the brute-force instances of tests/test_mobile_search_programme.py:
tests/data/mobile_search/s1.npz (scenario 1, cell.toml) and s3.npz (scenario 3, scenario3.toml).

    nice .venv/bin/python scripts/make_mobile_search_data.py [--cache-dir DIR]

Each instance is 30 valid poses of the scenario's real search input
(:func:`camplace.mobile.pipeline.search_input`): the greedy set for 3 sensors, the 8 poses that
see the most KSDF-weighted human, the 8 with the most free area, and random ones (seed 2026) up
to 30, in increasing row order. Small enough for brute force over every 3-subset, real enough
that greedy misses the optimum. What is stored keeps J exact for every subset of the 30:

- ``hv`` (packed bits) over the human bits some of the 30 see, plus (where there are any) one
  bit none of them sees carrying the KSDF of all such bits (a constant HS for every subset);
- the free cells as groups of cells that exactly the same of the 30 poses see (their KSDF
  summed: a union's FA is the same sum), ``fa_ptr`` / ``fa_ids`` per pose, ``cell_weight``;
- the scenario's ``w_hs``, ``w_fa`` and ``norm`` (|P_rh|·N).

The scan comes from the disk cache when a plan of the scenario has filled it (``camplace plan``
does), else it is scanned (scenario 1 about a minute, scenario 3 a few minutes on 2 cores). The
selection is deterministic; the files change only when the scan does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "sample_scenes" / "mobile_manipulator"
OUT = ROOT / "tests" / "data" / "mobile_search"
INSTANCES = {"s1": "cell.toml", "s3": "scenario3.toml"}
POSES = 30


def full_input(cell: Path, cache_dir: Path | None):
    """The scenario's SearchInput over every valid pose, as plan_mobile builds it."""
    from camplace.io.cache import DiskCache
    from camplace.mobile.cell import parse_mobile_cell
    from camplace.mobile.mounts import candidates
    from camplace.mobile.pipeline import _weights, prepare_world, search_input, with_candidates
    from camplace.mobile.robot import load_robot
    from camplace.mobile.store import cached_scan
    from camplace.pipeline import default_cache_dir

    spec = parse_mobile_cell(cell)
    model = load_robot(spec.mobile, spec.base_dir)
    world = prepare_world(spec, model=model)
    scenes = with_candidates(world, candidates(model, spec.sensors.mount))
    w_hs, w_fa = _weights(spec, scenes)
    table, _ = cached_scan(spec, world, scenes, True, DiskCache(cache_dir or default_cache_dir()))
    return search_input(scenes, table, w_hs, w_fa)


def pick(inp, count: int = POSES, seed: int = 2026) -> np.ndarray:
    from camplace.mobile.search import greedy

    v = len(inp.hv)
    rows = list(greedy(inp, 3)[-1].rows)
    seen = inp.hv.astype(np.float64) @ inp.bit_weight
    for score in (seen, np.asarray(inp.fa, np.float64)):
        order = np.lexsort((np.arange(v), -score))
        rows += [int(r) for r in order if int(r) not in rows][:8]
    rng = np.random.default_rng(seed)
    rest = np.setdiff1d(np.arange(v), rows)
    rows += [int(r) for r in rng.choice(rest, count - len(rows), replace=False)]
    return np.sort(np.asarray(rows, np.int64))


def instance(inp, rows: np.ndarray) -> dict:
    from camplace.mobile.programme import free_cell_matrix

    hv = inp.hv[rows]
    some = hv.any(axis=0)
    bits, bit_weight = hv[:, some], inp.bit_weight[some]
    if not some.all():
        bits = np.concatenate([bits, np.zeros((len(rows), 1), bool)], axis=1)
        bit_weight = np.concatenate([bit_weight, [inp.bit_weight[~some].sum()]])
    dense, weight = free_cell_matrix([inp.fa_set(int(r)) for r in rows])
    # cells seen by exactly the same poses are one group: every union's FA is a sum over groups
    sig = np.packbits(dense, axis=0).T
    _, group_first, group = np.unique(sig, axis=0, return_index=True, return_inverse=True)
    group = group.reshape(-1)
    order = np.argsort(group_first, kind="stable")          # groups numbered by their first cell
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    group = rank[group]
    cell_weight = np.bincount(group, weights=weight, minlength=len(order))
    members = np.zeros((len(rows), len(order)), bool)
    members[:, group] = dense
    ptr = np.zeros(len(rows) + 1, np.int64)
    ptr[1:] = np.cumsum(members.sum(axis=1))
    return {"hv": np.packbits(bits, axis=1), "bits": np.int64(bits.shape[1]), "bit_weight": bit_weight,
            "fa_ptr": ptr, "fa_ids": np.concatenate([np.flatnonzero(m) for m in members]).astype(np.int32),
            "cell_weight": cell_weight, "w_hs": np.float64(inp.w_hs), "w_fa": np.float64(inp.w_fa),
            "norm": np.float64(inp.norm), "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache-dir", type=Path, default=None, help="the disk cache a plan filled (default the CLI's)")
    ap.add_argument("--only", choices=sorted(INSTANCES), default=None)
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    for name, cell in INSTANCES.items():
        if args.only and name != args.only:
            continue
        inp = full_input(SCENES / cell, args.cache_dir)
        data = instance(inp, pick(inp))
        np.savez_compressed(OUT / f"{name}.npz", **data)
        print(f"{name}: {len(data['rows'])} of {len(inp.hv)} valid poses, {int(data['bits'])} human bits, "
              f"{len(data['cell_weight'])} free-cell groups -> {OUT / f'{name}.npz'} "
              f"({(OUT / f'{name}.npz').stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
