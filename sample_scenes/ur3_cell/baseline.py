"""The engineers' baseline for the UR3 cell: seeded "intuitive" camera placements.

Oščádal et al. 2023 (secs. 5-7) compare the planner with 30 technicians who each placed one,
two and three cameras by intuition. We cannot repeat that experiment, so this module draws
placements that follow what the paper reports about the subjects' choices (sec. 7, Fig. 16):

* **1 camera** — "Most subjects placed their camera inside an area located in front of the
  workplace (at the top), and some subjects chose locations on the sides": the camera goes
  into the ``front`` mount volume with probability 2/3, into ``left`` or ``right`` with 1/6
  each.
* **2 cameras** — "all subjects placed one camera on the left side and the second one on the
  right side": always one camera in ``left`` and one in ``right``.
* **3 cameras** — "Most subjects placed one camera on the left side, one in the middle, and
  one on the right side": always ``left``, ``front`` (the middle one, above the operator) and
  ``right``.

Within its volume each camera's position is uniform over the whole box (a continuous
position, not one of the planner's 5 cm candidates). Every camera is aimed, level with no
roll (image x horizontal, as a camera bolted to a bracket is), at a point drawn uniformly in
``AIM_BOX``: the bounding box of stations A, B and feeder C, from the table top up to the
feeder's top. That is where an engineer who knows the task would point a camera — at the work
between the stations — without the importance map the planner uses.

The generator is seeded: draw ``i`` for ``n`` cameras comes from its own random stream
(seed, n, i), so the first ``k`` placements of a longer run are exactly the placements of a
run with ``count = k`` (the test suite uses 10 per camera count, the demo 30).

    from baseline import intuitive_placements
    for placement in intuitive_placements(cell, n_cameras=2, count=30):
        placement.poses     # tuple of core.cell.camera.CameraPose
        placement.volumes   # ("left", "right")
        placement.targets   # aim points (m, world)

Run it directly to print the placements: ``python sample_scenes/ur3_cell/baseline.py [--count N]``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camplace.cell.camera import look_at

#: Default seed of the demo and the tests.
SEED = 2023

#: Mount volumes per camera count; a tuple of (name, probability) lists is one random choice.
VOLUME_PLAN = {
    1: ((("front", 2 / 3), ("left", 1 / 6), ("right", 1 / 6)),),
    2: ((("left", 1.0),), (("right", 1.0),)),
    3: ((("left", 1.0),), (("front", 1.0),), (("right", 1.0),)),
}

#: Aim points (m, world): the joint bounding box of station_A, station_B and feeder_C in
#: cell.toml, from the table top (z = 0.75) to the top of the feeder (z = 0.87).
AIM_BOX = ((-0.31, -0.21, 0.75), (0.40, 0.17, 0.87))


@dataclass(frozen=True)
class Placement:
    """One engineer's camera set: poses, the mount volume of each and the aim points."""

    poses: tuple
    volumes: tuple
    targets: tuple

    def as_dict(self) -> dict:
        return {"cameras": [dict(volume=v, look_at=[round(float(x), 6) for x in t], **p.as_dict())
                            for p, v, t in zip(self.poses, self.volumes, self.targets)]}


def _volume(cell, name):
    for vol in cell.mount_volumes:
        if vol.name == name:
            return np.asarray(vol.min, float), np.asarray(vol.max, float)
    raise KeyError(f"cell {cell.name!r} has no mount volume {name!r}; baseline.py expects front, left and right")


def draw_placement(cell, n_cameras: int, index: int, seed: int = SEED) -> Placement:
    """Placement ``index`` (0-based) for ``n_cameras`` cameras; the same arguments give the same placement."""
    if n_cameras not in VOLUME_PLAN:
        raise ValueError(f"n_cameras = {n_cameras}: the baseline covers 1, 2 or 3 cameras")
    rng = np.random.default_rng([seed, n_cameras, index])
    aim_lo, aim_hi = (np.asarray(v, float) for v in AIM_BOX)
    poses, volumes, targets = [], [], []
    for choices in VOLUME_PLAN[n_cameras]:
        names = [n for n, _ in choices]
        prob = np.array([p for _, p in choices], float)
        name = names[int(rng.choice(len(names), p=prob / prob.sum()))]
        lo, hi = _volume(cell, name)
        position = rng.uniform(lo, hi)
        target = rng.uniform(aim_lo, aim_hi)
        poses.append(look_at(position, target))
        volumes.append(name)
        targets.append(tuple(float(v) for v in target))
    return Placement(tuple(poses), tuple(volumes), tuple(targets))


def intuitive_placements(cell, n_cameras: int, count: int = 30, seed: int = SEED) -> list:
    """``count`` seeded placements of ``n_cameras`` cameras (a prefix of any longer run)."""
    return [draw_placement(cell, n_cameras, i, seed) for i in range(count)]


def evaluate_baseline(prepared, importance, counts=(1, 2, 3), samples: int = 30, seed: int = SEED, progress=None) -> dict:
    """Coverage c_rel (fraction) of every placement: ``{n: (placements, coverages)}``.

    Each placement is scored with :func:`core.stages.evaluate` and the prepared cell's
    visibility method (for ``embree`` the sight lines of the new positions are traced afresh).
    """
    from camplace.stages import evaluate

    out = {}
    total, done = len(counts) * samples, 0
    for n in counts:
        placements = intuitive_placements(prepared.cell, n, samples, seed)
        cov = []
        for p in placements:
            if progress is not None:
                progress("baseline placements", done, total)
            cov.append(evaluate(prepared, list(p.poses), importance).coverage)
            done += 1
        out[n] = (placements, np.array(cov))
    if progress is not None:
        progress("baseline placements", total, total)
    return out


def main(argv=None) -> int:
    from camplace.cell.cellfile import load_cell

    ap = argparse.ArgumentParser(description="Print the seeded intuitive placements of the UR3 cell.")
    ap.add_argument("--cell", type=Path, default=Path(__file__).with_name("cell.toml"))
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args(argv)
    cell = load_cell(args.cell)
    for n in VOLUME_PLAN:
        for i, p in enumerate(intuitive_placements(cell, n, args.count, args.seed)):
            cams = "; ".join(f"{v} ({', '.join(f'{x:.2f}' for x in pose.position)}) -> "
                             f"({', '.join(f'{x:.2f}' for x in t)})"
                             for pose, v, t in zip(p.poses, p.volumes, p.targets))
            print(f"{n} cam #{i:02d}: {cams}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
