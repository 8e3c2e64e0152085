"""The exact optimizer beside paper-greedy and local-search, and --min-cameras, on three cells (issue 19).

    .venv/bin/python benchmarks/exact_table.py [--cells ur3,panda,xarm7] [--counts 1,2,3,4]
        [--optimizers paper-greedy,local-search,exact] [--targets 0.99,0.999] [--timeout 900]
        [--time-limit S] [--cache-dir DIR] [--threads N] [--out benchmarks/results/exact_table.md]
    .venv/bin/python benchmarks/exact_table.py --quick     # smoke run: xarm7, 1-2 cameras, about 5 min

Every entry is one fresh ``camplace plan`` process (benchmarks/commands.py: start-up and imports
included), as a user runs it:

- per cell, first one untimed-for-the-table warm-up run (paper-greedy, 1 camera) that fills the
  cell's sight-line cache; its wall time is reported as the cell's cold plan. Every later run of
  the cell reads that cache (``--cache-dir``, one folder per cell), so its time is the selection
  plus loading the cache, not the sight lines;
- for each count k and optimizer: ``--max-cameras k --optimizer OPT --target-coverage 1.0`` (a
  target of 1 makes every optimizer use all k cameras, as benchmarks/optimizers.py does);
- for each target t: ``--min-cameras --target-coverage t --max-cameras M``, M = --min-max-cameras
  (default 6: xarm7's optimum with 4 cameras is 99.8765 %, so at 0.999 it answers 5 where M = 4
  could only say "none"; --quick: the largest count), with the default optimizer of
  --min-cameras, exact, unless --min-optimizer says otherwise.

Each run has a wall-clock limit (``--timeout``); a run past it, a refusal (exit 2, e.g. a memory
guard) or a failure is a row with its message, not the end of the benchmark. From each run's
plan.json the table takes coverage, upper bound (and bound − coverage), the optimizer's
proven/status flags, the stage timings, the candidate matrix's size and the reduction of the
max-coverage programme where the optimizer reports one: a dict under a key naming a reduction
(``*reduc*``) anywhere in ``optimizer_details``, ``min_cameras`` or ``upper_bound``, with
``rows_before``/``rows_after``/``groups_before``/``groups_after`` (or keys that say row/candidate
or group/column and before/after). Missing keys are blanks, so the script reads plans of
optimizers that report no reduction as well as those that do. The Markdown goes to stdout and to
``--out``, the raw numbers to the same path with ``.json``; both are rewritten after every run,
so a stopped run keeps its rows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from commands import cli_run  # noqa: E402  (benchmarks/commands.py, beside this script)

#: The three cells of issue 19: the paper's UR3, the Panda sample and the wall-hung xArm7.
CELLS = {"ur3": ROOT / "sample_scenes" / "ur3_cell" / "cell.toml",
         "panda": ROOT / "sample_scenes" / "panda_cell" / "cell.toml",
         "xarm7": ROOT / "benchmarks" / "cells" / "xarm7_wall" / "cell.toml"}
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "exact_table.md"


def _git(*args) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _cells(spec: str) -> dict:
    """name -> cell file; each item a name of CELLS or a path to a cell.toml (named by its folder)."""
    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        if item in CELLS:
            out[item] = CELLS[item]
        else:
            path = Path(item).resolve()
            if not path.is_file():
                raise SystemExit(f"--cells: {item} is neither one of {', '.join(CELLS)} nor a cell file")
            out[path.parent.name if path.name == "cell.toml" else path.stem] = path
    return out


def _failure(exc: Exception, timeout: float) -> dict:
    """The row fields of a run that gave no plan: refused (exit 2: the CLI's one-line CellError),
    timeout, or failed (any other exit; the last lines of stderr)."""
    if isinstance(exc, subprocess.TimeoutExpired):
        return {"status": "timeout", "message": f"killed after the {timeout:g} s limit"}
    m = re.search(r"failed \((-?\d+)\): (.*)", str(exc), re.S)
    code, err = (int(m.group(1)), m.group(2).strip()) if m else (None, str(exc))
    lines = [x for x in err.splitlines() if x.strip()]
    if code == 2:
        msg = next((x for x in reversed(lines) if x.startswith("camplace: error:")), lines[-1] if lines else "")
        return {"status": "refused", "exit": code, "message": msg.removeprefix("camplace: error:").strip()}
    return {"status": "failed", "exit": code, "message": " | ".join(lines[-3:])}


_REDUCTION_KEY = re.compile(r"reduc", re.I)
#: A key that is itself a before/after count (rows_before, groups_after, before_candidates, ...).
_COUNT_KEY = re.compile(r"(row|candidate|group|column)s?_(before|after)|(before|after)_(row|candidate|group|column)s?", re.I)
#: What a reduction report's keys may call its rows and its groups.
_WHAT = {"rows": ("row", "candidate"), "groups": ("group", "column")}


def _reductions(doc: dict) -> list:
    """[(dotted path, dict)] of every reduction report in a plan document, anywhere below
    ``optimizer_details``, ``min_cameras`` and ``upper_bound`` (where an optimizer may put it):
    a dict with a before/after count among its own keys (the exact search's report:
    ``optimizer_details.exact_search.rows_before``), or, under a key naming a reduction, a dict
    whose own keys say before/after (``reduction: {before: {rows: ...}, after: ...}``); lists and
    dicts of them (e.g. one per camera count) give one report each."""
    found = []

    def walk(obj, path, in_reduction):
        if isinstance(obj, dict):
            own = [str(key).lower() for key in obj]
            if any(_COUNT_KEY.search(key) for key in own) or \
                    (in_reduction and any("before" in key or "after" in key for key in own)):
                found.append((path, obj))
                return
            for key, value in obj.items():
                walk(value, f"{path}.{key}", in_reduction or bool(_REDUCTION_KEY.search(str(key))))
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                walk(v, f"{path}[{i}]", in_reduction)

    for top in ("optimizer_details", "min_cameras", "upper_bound"):
        walk(doc.get(top), top, False)
    return found


def _count(report: dict, what: tuple, when: str):
    """The first integer count of a reduction report whose (flattened, lower-case) key names one
    of ``what`` and ``when`` ("before"/"after"): rows_before, before.rows, candidates_after, ..."""
    flat = {}

    def walk(obj, path):
        if isinstance(obj, dict):
            for key, value in obj.items():
                walk(value, f"{path}.{key}".lower())
        elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
            flat[path] = obj

    walk(report, "")
    return next((v for k, v in flat.items() if when in k and any(w in k for w in what)), None)


def _before_after(reports: list) -> dict:
    """rows/groups before and after of each reduction report (None where a report lacks one)."""
    out = []
    for path, rep in reports:
        out.append({"path": path, **{f"{name}_{when}": _count(rep, what, when)
                                     for name, what in _WHAT.items() for when in ("before", "after")}})
    return out


def plan_fields(doc: dict) -> dict:
    """The table's numbers from one plan.json document; every key optional."""
    details = doc.get("optimizer_details") or {}
    bound = doc.get("upper_bound") or {}
    timings = doc.get("timings_s") or {}
    stop = str(doc.get("stop_reason") or "")
    proven = details.get("proven_optimal")
    if proven is None and re.search(r"\boptimal\b", stop) and not re.search(r"\bnot\b", stop):
        proven = True
    reductions = _before_after(_reductions(doc))
    matrix = details.get("matrix") if isinstance(details.get("matrix"), dict) else {}
    coverage, value = doc.get("coverage"), bound.get("value")
    return {"cameras": len(doc.get("cameras") or []), "coverage": coverage,
            "upper_bound": value, "bound_gap": None if value is None or coverage is None else value - coverage,
            "within_pct": bound.get("within_pct"), "bound_kind": bound.get("kind"), "bound_over": bound.get("over"),
            "stop_reason": stop, "proven_optimal": proven, "solver_status": details.get("status"),
            "single_failure_coverage": doc.get("single_failure_coverage"), "min_cameras": doc.get("min_cameras"),
            "selection_s": timings.get("selection"), "upper_bound_s": timings.get("upper_bound"),
            "matrix_s": timings.get("matrix"), "solve_s": timings.get("solve"), "total_s": timings.get("total"),
            "cache": timings.get("cache"), "timings_s": timings, "matrix_rows": matrix.get("rows"),
            "matrix_groups": matrix.get("groups"), "reductions": reductions}


def read_plan(path: Path) -> dict:
    """:func:`plan_fields` of a plan.json file."""
    return plan_fields(json.loads(Path(path).read_text()))


def run_one(cell: Path, out: Path, cache: Path, extra: list, timeout: float, threads) -> dict:
    """One fresh ``camplace plan`` process: wall/CPU seconds, the load average before it, and
    either read_plan's numbers (status ok) or _failure's."""
    args = ["plan", cell, "--out", out, "--cache-dir", cache, "--quiet", *extra]
    if threads:
        args += ["--threads", threads]
    row = {"args": " ".join(str(a) for a in args[1:]), "load_average": os.getloadavg()[0]}
    t0 = time.perf_counter()
    try:
        wall, cpu = cli_run(args, cwd=ROOT, timeout=timeout)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        return {**row, "wall_s": time.perf_counter() - t0, **_failure(exc, timeout)}
    return {**row, "status": "ok", "wall_s": wall, "cpu_s": cpu, **read_plan(out / "plan.json")}


# --- Markdown --------------------------------------------------------------------------------

def _pct(x, digits=3):
    return "" if x is None else f"{100 * x:.{digits}f}"


def _num(x, fmt="{:.1f}"):
    return "" if x is None else fmt.format(x)


#: The plan's bound equal to its coverage within this (fraction) proves it optimal over the
#: bound's candidate set (issue 19: "optimal over its candidates" at 1e-6).
PROOF_TOL = 1e-6


def _proven(r) -> str:
    if r.get("proven_optimal") is True:
        return "yes"
    if r.get("bound_gap") is not None and r["bound_gap"] <= PROOF_TOL:
        return "yes (bound)"
    if r.get("proven_optimal") is False:
        return "no" + (f" ({r['solver_status']})" if r.get("solver_status") else "")
    return "no"


def _gap_pp(r) -> str:
    """bound − coverage in percentage points."""
    return "" if r.get("bound_gap") is None else f"{100 * r['bound_gap']:.3f}"


def _pairs(r, what: str) -> str:
    """'before → after' of every distinct reduction the run reported ('' where none did)."""
    seen = []
    for red in r.get("reductions") or []:
        b, a = red.get(f"{what}_before"), red.get(f"{what}_after")
        if b is None and a is None:
            continue
        # one side missing: e.g. one camera, every row scored and nothing reduced
        text = f"{_num(b, '{:g}') or 'n/a'} → {_num(a, '{:g}') or 'n/a'}"
        if text not in seen:
            seen.append(text)
    return ", ".join(seen)


def _note(r) -> str:
    if r["status"] != "ok":
        return f"**{r['status']}**: {r.get('message', '')}".replace("|", "/")
    return r.get("stop_reason", "").replace("|", "/")


FIXED_HEADER = ("| cameras | optimizer | used | coverage % | bound % | bound − coverage pp | proven | selection s | "
                "wall s | rows before → after | groups before → after | load | stop / note |")
MIN_HEADER = ("| target | optimizer | max | min cameras | coverage % | bound − coverage pp | set optimal | selection s | "
              "wall s | rows before → after | groups before → after | load | proof / note |")


def markdown(meta: dict, cells: dict) -> str:
    limit = "" if meta["time_limit_s"] is None else f", --time-limit {meta['time_limit_s']:g} s"
    lines = ["# Exact optimizer beside paper-greedy and local-search (issue 19)", "",
             f"Generated by `{meta['command']}` on {meta['date']} at commit {meta['commit']}"
             f"{' with uncommitted changes in ' + ', '.join(meta['dirty']) if meta['dirty'] else ''}; {meta['cpus']} CPUs ({meta['processor']}), "
             f"per-run limit {meta['timeout_s']:g} s"
             f"{limit}.",
             "Every entry is a fresh `camplace plan` process reading the cell's warm sight-line cache; "
             "*selection s* is plan.json's `timings_s.selection`, *wall s* the whole process (start-up, cache load, "
             "importance, selection, bound, writing). *load* is the 1-minute load average before the run "
             "(the machine may be shared). Coverage and bound are % of the cell's importance; *bound − coverage* is in "
             "percentage points; *proven* is the optimizer's own flag, or *yes (bound)* where the bound is within "
             f"{PROOF_TOL:g} of the coverage. *rows/groups before → after* is the reduction of the max-coverage "
             "programme the plan reports (blank: none reported). In the --min-cameras tables *set optimal* says whether "
             "the answered set is proven the best of its count; whether the count is the fewest is the proof note.", ""]
    for name, c in cells.items():
        cold = c.get("cold") or {}
        lines += [f"## {name} (`{c['path']}`)", ""]
        if cold:
            if cold.get("status") == "ok":
                sight = (cold.get("timings_s") or {}).get("sight_lines")
                lines += [f"Warm-up plan (paper-greedy, 1 camera; sight-line cache {cold.get('cache')}): "
                          f"{_num(cold.get('wall_s'))} s wall, {_num(cold.get('cpu_s'))} s CPU, sight lines "
                          f"{_num(sight)} s. The runs below read the cache it filled.", ""]
            else:
                lines += [f"Warm-up plan (paper-greedy, 1 camera): **{cold.get('status')}** after "
                          f"{_num(cold.get('wall_s'))} s: {cold.get('message', '')}; the cell's runs were skipped.", ""]
        fixed = [r for r in c["rows"] if r["kind"] == "max-coverage"]
        if fixed:
            lines += [FIXED_HEADER, "|---:|---|---:|---:|---:|---:|---|---:|---:|---|---|---:|---|"]
            for r in fixed:
                ok = r["status"] == "ok"
                lines.append(f"| {r['k']} | {r['optimizer']} | {r.get('cameras', '') if ok else ''} | {_pct(r.get('coverage'))} | "
                             f"{_pct(r.get('upper_bound'))} | {_gap_pp(r)} | "
                             f"{_proven(r) if ok else ''} | {_num(r.get('selection_s'))} | {_num(r.get('wall_s'))} | "
                             f"{_pairs(r, 'rows')} | {_pairs(r, 'groups')} | {_num(r.get('load_average'), '{:.1f}')} | "
                             f"{_note(r)} |")
            lines.append("")
        mins = [r for r in c["rows"] if r["kind"] == "min-cameras"]
        if mins:
            lines += [MIN_HEADER, "|---:|---|---:|---:|---:|---:|---|---:|---:|---|---|---:|---|"]
            for r in mins:
                mc = r.get("min_cameras") or {}
                count = mc.get("count", "") if r["status"] == "ok" else ""
                note = (mc.get("proof") or r.get("stop_reason", "")) if r["status"] == "ok" else _note(r)
                lines.append(f"| {r['target']:g} | {r['optimizer']} | {r['k']} | {'none' if count is None else count} | "
                             f"{_pct(r.get('coverage'))} | {_gap_pp(r)} | {_proven(r) if r['status'] == 'ok' else ''} | "
                             f"{_num(r.get('selection_s'))} | {_num(r.get('wall_s'))} | {_pairs(r, 'rows')} | "
                             f"{_pairs(r, 'groups')} | {_num(r.get('load_average'), '{:.1f}')} | "
                             f"{str(note).replace('|', '/')} |")
            lines.append("")
    return "\n".join(lines)


#: The full table's settings, and --quick's: one cell (the smallest cold plan of the three),
#: 1-2 cameras, no local search (46-62 s a run on xarm7), one target and a short solver limit,
#: written outside the repository so a smoke run never replaces the table's results.
FULL = {"cells": "ur3,panda,xarm7", "counts": "1,2,3,4", "optimizers": "paper-greedy,local-search,exact",
        "targets": "0.99,0.999", "min_max_cameras": 6, "timeout": 900.0, "time_limit": None, "out": DEFAULT_OUT}
QUICK = {"cells": "xarm7", "counts": "1,2", "optimizers": "paper-greedy,exact", "targets": "0.99",
         "timeout": 300.0, "time_limit": 30.0, "out": Path(tempfile.gettempdir()) / "camplace_exact_table_quick.md"}


def _dirty(porcelain: str | None) -> list:
    """Paths of ``git status --porcelain`` lines ('XY path'; the first line's X may be the blank
    that a stripped output lost)."""
    return [line.split(None, 1)[1] for line in (porcelain or "").splitlines() if len(line.split(None, 1)) == 2]


def parse_args(argv=None):
    """The options, with --quick's or the full table's values where none was given."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 epilog="cells: " + ", ".join(f"{k} = {v.relative_to(ROOT)}" for k, v in CELLS.items()))
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: " + ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items())
                    + " unless given (about 5 min on 2 cores)")
    ap.add_argument("--cells", help=f"comma list of cell names or cell.toml paths (default {FULL['cells']})")
    ap.add_argument("--counts", help=f"camera counts, comma list (default {FULL['counts']})")
    ap.add_argument("--optimizers", help=f"comma list (camplace plan --optimizer; default {FULL['optimizers']})")
    ap.add_argument("--targets", help=f"--min-cameras targets, comma list ('' for none; default {FULL['targets']})")
    ap.add_argument("--min-optimizer", default=None, help="optimizer of the --min-cameras runs (default: the CLI's, exact)")
    ap.add_argument("--min-max-cameras", type=int, default=None,
                    help=f"--max-cameras of the --min-cameras runs (default {FULL['min_max_cameras']}; "
                         "--quick: the largest of --counts)")
    ap.add_argument("--timeout", type=float, help=f"wall-clock limit of each run, s (default {FULL['timeout']:g})")
    ap.add_argument("--time-limit", type=float, help="camplace plan --time-limit, s (default: the CLI's, 120)")
    ap.add_argument("--threads", type=int, default=None, help="camplace plan --threads (default: the CLI's, one per core)")
    ap.add_argument("--cache-dir", type=Path, default=None,
                    help="root of the per-cell sight-line caches (default: a temporary folder, removed at the end)")
    ap.add_argument("--out", type=Path, help=f"Markdown file; the raw numbers go beside it as .json "
                                             f"(default {DEFAULT_OUT.relative_to(ROOT)})")
    args = ap.parse_args(argv)
    for key, value in (QUICK if args.quick else FULL).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    cells = _cells(args.cells)
    counts = [int(x) for x in args.counts.split(",") if x.strip()]
    optimizers = [x.strip() for x in args.optimizers.split(",") if x.strip()]
    targets = [float(x) for x in args.targets.split(",") if x.strip()]
    if not counts:
        raise SystemExit("--counts: give at least one camera count")
    # A kill (SIGTERM) as an exception: subprocess.run then kills the running plan, and the
    # finally below removes the work folder (its caches are gigabytes) and keeps the rows so far.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    work = Path(tempfile.mkdtemp(prefix="camplace-exact-table-"))
    cache_root = args.cache_dir or work / "cache"
    extra_common = ["--time-limit", args.time_limit] if args.time_limit else []
    json_out = args.out.with_suffix(".json")
    meta = {"command": " ".join(["benchmarks/exact_table.py", *(argv if argv is not None else sys.argv[1:])]),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": (_git("rev-parse", "--short", "HEAD") or "?"),
            # The planner's code as it was run: uncommitted and new files under core/ (a shared tree).
            "dirty": _dirty(_git("status", "--porcelain", "core")),
            "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "quick": args.quick, "timeout_s": args.timeout, "time_limit_s": args.time_limit,
            "threads": args.threads, "counts": counts, "optimizers": optimizers, "targets": targets,
            "min_max_cameras": args.min_max_cameras}
    results: dict = {}

    def save():
        text = markdown(meta, results)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
        json_out.write_text(json.dumps({"meta": meta, "cells": results}, indent=1, default=str) + "\n")
        return text

    try:
        for name, cell in cells.items():
            cache = cache_root / name
            rel = cell.relative_to(ROOT) if cell.is_relative_to(ROOT) else cell
            res = results[name] = {"path": str(rel), "rows": []}
            # The warm-up fills the cache; the table's runs then time the selection, not the sight lines.
            cold = run_one(cell, work / name / "cold", cache, ["--max-cameras", "1", "--optimizer", "paper-greedy"],
                           args.timeout, args.threads)
            res["cold"] = cold
            print(f"{name}: cold plan {cold['wall_s']:.1f} s ({cold.get('cache') or cold['status']})", file=sys.stderr, flush=True)
            save()
            if cold["status"] != "ok":
                # Without a filled cache every run would redo (and fail) the same cold stages.
                print(f"{name}: skipped: the warm-up gave no plan ({cold.get('message', '')})", file=sys.stderr)
                continue
            runs = [("max-coverage", k, opt, None, ["--max-cameras", k, "--optimizer", opt, "--target-coverage", "1.0"])
                    for k in counts for opt in optimizers]
            for t in targets:
                opt = args.min_optimizer or "exact"
                k_max = args.min_max_cameras or max(counts)
                runs.append(("min-cameras", k_max, opt, t, ["--min-cameras", "--max-cameras", k_max,
                                                                  "--target-coverage", t, "--optimizer", opt]))
            for i, (kind, k, opt, target, extra) in enumerate(runs):
                out = work / name / f"run{i}"
                row = {"kind": kind, "k": k, "optimizer": opt, "target": target,
                       **run_one(cell, out, cache, extra + extra_common, args.timeout, args.threads)}
                shutil.rmtree(out, ignore_errors=True)
                res["rows"].append(row)
                what = f"{kind} k={k}" + (f" target={target:g}" if target is not None else "")
                got = (f"coverage {_pct(row.get('coverage'))} % bound {_pct(row.get('upper_bound'))} % "
                       f"selection {_num(row.get('selection_s'))} s" if row["status"] == "ok"
                       else f"{row['status']}: {row.get('message', '')}")
                print(f"{name}: {opt} {what}: {got}; wall {row['wall_s']:.1f} s", file=sys.stderr, flush=True)
                save()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(save())
    print(f"wrote {args.out} and {json_out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
