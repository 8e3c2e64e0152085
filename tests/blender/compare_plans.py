#!/usr/bin/env python3
"""Compare a plan made by the real Blender add-on with the core CLI's plan of the same cell.

    compare_plans.py REFERENCE.json CANDIDATE.json [--evaluation EVALUATION.json]

REFERENCE is the core CLI's ``plan.json`` (``camplace plan``), CANDIDATE the add-on's
(``blender -b FILE.blend --command camplace plan``) on the same cell. Checked:

- both are ``camplace.plan/1`` documents with the same number of cameras;
- camera ``position`` equal within ``--pos-tol`` (1e-6 m), camera by camera in selection order;
- camera ``forward`` (unit optical axis) equal within ``--fwd-tol`` (1e-3 per component: Blender
  stores float32 vertices, which moves the aim slightly, see docs/blender_addon.md);
- each camera's cumulative ``coverage`` within ``--cam-cov-tol`` (1e-6; tier 1's test allows 1e-3);
- the plan's ``coverage`` equal within ``--cov-tol`` (1e-6).

With ``--evaluation`` (repeatable): a ``camplace.evaluation/1`` document of the first n of the
CANDIDATE's cameras (``--command camplace evaluate --cameras FILE --out DIR``); its cameras must
be those (positions within ``--pos-tol``) and its ``coverage`` the candidate's cumulative
coverage after camera n (for all cameras: the plan's ``coverage``) within ``--cov-tol``.

Exit status 0 when everything agrees (one summary line), 1 with one line per difference that
names the field and both numbers, 2 for an unreadable file. Needs only the standard library.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

PLAN_FORMAT = "camplace.plan/1"
EVALUATION_FORMAT = "camplace.evaluation/1"


@dataclass(frozen=True)
class Tolerances:
    position: float = 1e-6  # m
    forward: float = 1e-3  # per component of the unit optical axis
    coverage: float = 1e-6  # the plan's c_rel (fraction)
    camera_coverage: float = 1e-6  # each camera's cumulative c_rel


def _vec(value, n: int, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f"{where}: expected {n} numbers, got {value!r}")
    return [float(v) for v in value]


def _fmt(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(f"{float(x):.9f}" for x in v) + "]"
    return f"{float(v):.9f}"


def _close_vec(a, b, tol: float) -> tuple[bool, float]:
    d = max(abs(x - y) for x, y in zip(a, b))
    return d <= tol and all(math.isfinite(x) for x in a + b), d


def _check_format(doc: dict, want: str, label: str) -> list[str]:
    got = doc.get("format") if isinstance(doc, dict) else None
    if got != want:
        return [f"{label}: format is {got!r}, expected {want!r}"]
    if not isinstance(doc.get("cameras"), list):
        return [f"{label}: no 'cameras' list"]
    return []


def compare_plans(ref: dict, cand: dict, tol: Tolerances = Tolerances(),
                  ref_label: str = "core", cand_label: str = "blender") -> list[str]:
    """The differences between two plan documents, one readable line each (empty: they agree)."""
    errors = _check_format(ref, PLAN_FORMAT, ref_label) + _check_format(cand, PLAN_FORMAT, cand_label)
    if errors:
        return errors
    rc, cc = ref["cameras"], cand["cameras"]
    if len(rc) != len(cc):
        errors.append(f"number of cameras: {ref_label} {len(rc)}, {cand_label} {len(cc)}")
    for i, (a, b) in enumerate(zip(rc, cc)):
        name = f"camera {i} ({a.get('name', '?')} / {b.get('name', '?')})"
        try:
            pa, pb = _vec(a.get("position"), 3, f"{ref_label} {name} position"), _vec(b.get("position"), 3, f"{cand_label} {name} position")
            fa, fb = _vec(a.get("forward"), 3, f"{ref_label} {name} forward"), _vec(b.get("forward"), 3, f"{cand_label} {name} forward")
        except ValueError as exc:
            errors.append(str(exc))
            continue
        ok, d = _close_vec(pa, pb, tol.position)
        if not ok:
            errors.append(f"{name} position: {ref_label} {_fmt(pa)}, {cand_label} {_fmt(pb)} "
                          f"(max difference {d:.3g} m > {tol.position:g})")
        ok, d = _close_vec(fa, fb, tol.forward)
        if not ok:
            errors.append(f"{name} forward: {ref_label} {_fmt(fa)}, {cand_label} {_fmt(fb)} "
                          f"(max difference {d:.3g} > {tol.forward:g})")
        if "coverage" in a or "coverage" in b:
            ca, cb = a.get("coverage"), b.get("coverage")
            if ca is None or cb is None or not abs(float(ca) - float(cb)) <= tol.camera_coverage:
                errors.append(f"{name} cumulative coverage: {ref_label} {ca}, {cand_label} {cb} "
                              f"(tolerance {tol.camera_coverage:g})")
    ca, cb = ref.get("coverage"), cand.get("coverage")
    if not isinstance(ca, (int, float)) or not isinstance(cb, (int, float)) or not abs(ca - cb) <= tol.coverage:
        diff = f", difference {abs(ca - cb):.3g}" if isinstance(ca, (int, float)) and isinstance(cb, (int, float)) else ""
        errors.append(f"plan coverage: {ref_label} {ca}, {cand_label} {cb} (tolerance {tol.coverage:g}{diff})")
    return errors


def compare_evaluation(plan: dict, evaluation: dict, tol: Tolerances = Tolerances(),
                       plan_label: str = "blender plan", eval_label: str = "blender evaluation") -> list[str]:
    """The differences between a plan and the evaluation of its first n cameras (n = all, or fewer)."""
    errors = _check_format(plan, PLAN_FORMAT, plan_label) + _check_format(evaluation, EVALUATION_FORMAT, eval_label)
    if errors:
        return errors
    pc, ec = plan["cameras"], evaluation["cameras"]
    n = len(ec)
    if not 0 < n <= len(pc):
        return [f"number of cameras: {plan_label} {len(pc)}, {eval_label} {n} (expected 1..{len(pc)})"]
    for i, (a, b) in enumerate(zip(pc, ec)):
        try:
            pa, pb = _vec(a.get("position"), 3, f"{plan_label} camera {i}"), _vec(b.get("position"), 3, f"{eval_label} camera {i}")
        except ValueError as exc:
            errors.append(str(exc))
            continue
        ok, d = _close_vec(pa, pb, tol.position)
        if not ok:
            errors.append(f"camera {i} position: {plan_label} {_fmt(pa)}, {eval_label} {_fmt(pb)} (max difference {d:.3g} m)")
    if n == len(pc):
        what, want = "coverage", plan.get("coverage")
    else:
        what, want = f"coverage of the first {n} of {len(pc)} cameras", pc[n - 1].get("coverage")
    got = evaluation.get("coverage")
    if not isinstance(want, (int, float)) or not isinstance(got, (int, float)) or not abs(want - got) <= tol.coverage:
        errors.append(f"{what}: {plan_label} {want}, {eval_label} {got} (tolerance {tol.coverage:g})")
    return errors


def _load(path: Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference", type=Path, help="the core CLI's plan.json")
    ap.add_argument("candidate", type=Path, help="the Blender add-on's plan.json of the same cell")
    ap.add_argument("--evaluation", type=Path, action="append", default=[],
                    help="evaluation.json of the candidate's first n cameras (repeatable)")
    d = Tolerances()
    ap.add_argument("--pos-tol", type=float, default=d.position)
    ap.add_argument("--fwd-tol", type=float, default=d.forward)
    ap.add_argument("--cov-tol", type=float, default=d.coverage)
    ap.add_argument("--cam-cov-tol", type=float, default=d.camera_coverage)
    args = ap.parse_args(argv)
    tol = Tolerances(args.pos_tol, args.fwd_tol, args.cov_tol, args.cam_cov_tol)
    try:
        ref, cand = _load(args.reference), _load(args.candidate)
        evs = [(path, _load(path)) for path in args.evaluation]
    except (OSError, ValueError) as exc:
        print(f"compare_plans: cannot read: {exc}", file=sys.stderr)
        return 2
    errors = compare_plans(ref, cand, tol)
    if not _check_format(cand, PLAN_FORMAT, "blender"):
        for path, ev in evs:
            errors += [f"{path.parent.name}/{path.name}: {e}" for e in compare_evaluation(cand, ev, tol)]
    if errors:
        print(f"compare_plans: FAIL: {args.candidate} differs from {args.reference}"
              + "".join(f" / {path}" for path, _ in evs) + ":", file=sys.stderr)
        for e in errors:
            print(f"  {e}", file=sys.stderr)
        return 1
    n = len(ref["cameras"])
    dpos = max((max(abs(x - y) for x, y in zip(a["position"], b["position"]))
                for a, b in zip(ref["cameras"], cand["cameras"])), default=0.0)
    dfwd = max((max(abs(x - y) for x, y in zip(a["forward"], b["forward"]))
                for a, b in zip(ref["cameras"], cand["cameras"])), default=0.0)
    msg = (f"compare_plans: OK: {n} cameras, max position difference {dpos:.2g} m, max forward difference "
           f"{dfwd:.2g}, coverage core {ref['coverage']} blender {cand['coverage']}")
    for path, ev in evs:
        msg += f", evaluation of {len(ev['cameras'])} cameras {ev['coverage']}"
    print(msg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
