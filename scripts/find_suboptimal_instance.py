"""Find a real-cell instance where lazy greedy and local search both miss the max-coverage optimum.

Walks the instances of tests/test_known_optimum.py in a fixed order — for each cell (arm2,
then ur3): its best-scoring rows, then seeded choices of rows, seeds 0, 1, 2, ... — and for
each camera count k = 2, 3 compares lazy greedy and local search (started from it) with the
brute-force optimum. Prints every instance it looks at and stops at the first where both are
below the optimum by more than 1e-9; that instance is ``SUBOPTIMAL`` in the test file.

    .venv/bin/python scripts/find_suboptimal_instance.py [--seeds 20]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import test_known_optimum as t                                         # noqa: E402
from camplace.selection import maxcover as mc                         # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeded row choices to try per cell")
    args = ap.parse_args(argv)
    for cell in t.CELLS:
        for how, seed in [("best", 0)] + [("seed", s) for s in range(args.seeds)]:
            inst = t.instance(cell, how, seed)
            for k in range(2, t.K_MAX + 1):
                lazy = mc.lazy_greedy(inst.sub, k)
                ls = mc.local_search(inst.sub, lazy.chosen)
                best = inst.brute[k]
                print(f"{inst.name} k={k}: optimum {best:.9f}, lazy greedy {lazy.coverage:.9f}, "
                      f"local search {ls.coverage:.9f}")
                if lazy.coverage < best - 1e-9 and ls.coverage < best - 1e-9:
                    print(f"found: SUBOPTIMAL = ({cell!r}, {how!r}, {seed}, {k})")
                    return 0
    print("none found")
    return 1


if __name__ == "__main__":
    sys.exit(main())
