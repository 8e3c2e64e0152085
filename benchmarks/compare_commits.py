"""Before/after timings of whole ``camplace`` commands: this working tree against a fixed older commit.

    python benchmarks/compare_commits.py REF [--repeat N] [--cases arm2,ur3,...] [--out FILE.json]

Machines differ (the same commit ran 1.6x slower on one project VM than on another), so speed is
stated as a ratio measured in one run: the reference commit is checked out into a temporary git
worktree, both trees run the same commands with the same venv (``python -m camplace`` with the tree's
``core/`` first on ``sys.path`` under the name ``camplace``), alternating ``ref, new, ref, new, ...`` so
that a change of machine load hits both alike. Each command is a fresh process (start-up included),
with ``--no-cache`` for a cold plan; a ``*_replan`` case first fills one cache per tree (untimed), then
times re-plans with a different camera count against it. The plans of the two trees are compared
too (camera positions, directions and coverage): a speed-up that changed the answer is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from commands import cli_run  # benchmarks/commands.py, beside this script

ROOT = Path(__file__).resolve().parents[1]

#: name → (cell file relative to the repository, extra ``camplace plan`` arguments, re-plan arguments or None)
CASES = {
    "arm2": ("tests/data/arm2_cell.toml", [], None),
    "ur3": ("sample_scenes/ur3_cell/cell.toml", ["--max-cameras", "3", "--target-coverage", "0.999"], None),
    "ur3_replan": ("sample_scenes/ur3_cell/cell.toml", ["--max-cameras", "3", "--target-coverage", "0.999"],
                   ["--max-cameras", "2", "--target-coverage", "0.999"]),
    "panda": ("sample_scenes/panda_cell/cell.toml", [], None),
    "mobile_s1": ("sample_scenes/mobile_manipulator/cell.toml", [], None),
}


def _package_dir(tree: Path, scratch: Path) -> Path:
    """A folder holding ``camplace`` → ``tree/core``, to put first on PYTHONPATH."""
    folder = scratch / f"pkg_{abs(hash(str(tree)))}"
    folder.mkdir(exist_ok=True)
    link = folder / "camplace"
    if not link.exists():
        link.symlink_to(tree / "core", target_is_directory=True)
    return folder


def _run(tree: Path, pkg: Path, args: list, env_extra: dict) -> tuple:
    """(wall s, CPU s) of one ``python -m camplace`` process of ``tree`` (its core/ first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(pkg), PYTHONDONTWRITEBYTECODE="1", **env_extra)
    return cli_run(args, cwd=tree, env=env)


def _plan_summary(plan_json: Path) -> dict:
    doc = json.loads(plan_json.read_text())
    keep = ("cameras", "sensors", "coverage", "cost", "proven_optimal")
    summary = {k: doc[k] for k in keep if k in doc}
    if not summary:
        raise RuntimeError(f"{plan_json} holds none of {keep}: not a plan this benchmark can compare")
    return summary


def measure(ref_tree: Path, new_tree: Path, names: list, repeat: int, scratch: Path) -> dict:
    trees = {"ref": ref_tree, "new": new_tree}
    pkgs = {k: _package_dir(t, scratch) for k, t in trees.items()}
    results = {}
    for name in names:
        cell, plan_args, replan_args = CASES[name]
        runs = {"ref": [], "new": []}
        plans = {}
        caches = {}
        if replan_args is not None:
            # One untimed plan per tree fills its own cache; every timed run is then a re-plan.
            for side in ("ref", "new"):
                caches[side] = scratch / f"cache_{name}_{side}"
                _run(trees[side], pkgs[side], ["plan", str(trees[side] / cell), *plan_args, "--cache-dir",
                                               str(caches[side]), "--quiet", "--out", str(scratch / f"{name}_{side}_fill")], {})
        for i in range(repeat):
            for side in ("ref", "new"):
                tree = trees[side]
                out = scratch / f"{name}_{side}_{i}"
                if replan_args is None:
                    args = ["plan", str(tree / cell), *plan_args, "--no-cache", "--quiet", "--out", str(out)]
                else:
                    args = ["plan", str(tree / cell), *replan_args, "--cache-dir", str(caches[side]), "--quiet",
                            "--out", str(out)]
                wall, cpu = _run(tree, pkgs[side], args, {})
                runs[side].append({"wall_s": wall, "cpu_s": cpu})
                plans[side] = _plan_summary(out / "plan.json")
                print(f"{name:12s} {side} run {i + 1}: wall {wall:7.2f} s  cpu {cpu:7.2f} s", flush=True)
        med = {s: statistics.median(r["wall_s"] for r in runs[s]) for s in runs}
        results[name] = {"runs": runs, "median_wall_s": med, "ratio_new_over_ref": med["new"] / med["ref"],
                         "same_plan": plans["ref"] == plans["new"]}
        print(f"{name:12s} median ref {med['ref']:.2f} s, new {med['new']:.2f} s, new/ref {med['new'] / med['ref']:.3f}, "
              f"same plan: {plans['ref'] == plans['new']}", flush=True)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref", help="the older commit to compare against (any git revision)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    names = [n for n in args.cases.split(",") if n]
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; choose from {sorted(CASES)}")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    ref = subprocess.run(["git", "rev-parse", args.ref], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="camplace-bench-") as tmp:
        scratch = Path(tmp)
        ref_tree = scratch / "ref"
        subprocess.run(["git", "worktree", "add", "--detach", str(ref_tree), ref], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            results = measure(ref_tree, ROOT, names, args.repeat, scratch)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(ref_tree)], cwd=ROOT, capture_output=True)
    doc = {"ref": ref, "new": f"{head} (working tree)", "machine": os.uname().nodename, "cpus": os.cpu_count(),
           "repeat": args.repeat, "cases": results}
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
