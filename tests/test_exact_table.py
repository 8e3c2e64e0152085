"""benchmarks/exact_table.py without planning: plan.json fields to table rows, and the Markdown.

The benchmark runs for an hour or more, so a broken column or a renamed plan.json key would
otherwise show only at its end; these feed it made-up plan documents and failed runs.
"""

import importlib.util
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def table():
    spec = importlib.util.spec_from_file_location("camplace_bench_exact_table", ROOT / "benchmarks" / "exact_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def plan_doc(coverage, bound, cameras, optimizer_details=None, stop="max_cameras", min_cameras=None):
    """A plan.json document as core/io/export.py writes it (only the keys the table reads)."""
    doc = {"cameras": [{"name": f"CamPlace_Camera_{i + 1}"} for i in range(cameras)], "coverage": coverage,
           "stop_reason": stop, "single_failure_coverage": 0.5,
           "upper_bound": None if bound is None else {"value": bound, "kind": "test", "within_pct": 1.0, "over": "x"},
           "timings_s": {"selection": 12.34, "upper_bound": 0.5, "total": 20.0, "cache": "hit"}}
    if optimizer_details is not None:
        doc["optimizer_details"] = optimizer_details
    if min_cameras is not None:
        doc["min_cameras"] = min_cameras
    return doc


def cells(table):
    reduction = {"rows_before": 2049, "rows_after": 312, "groups_before": 69080, "groups_after": 5210,
                 "dominated_rows": 1737, "seconds": 1.2}
    run = {"args": "...", "load_average": 3.2, "status": "ok", "wall_s": 25.0, "cpu_s": 20.0}
    rows = [
        # paper-greedy: no optimizer_details, a bound, no reduction
        {"kind": "max-coverage", "k": 1, "optimizer": "paper-greedy", "target": None, **run,
         **table.plan_fields(plan_doc(0.9142, 0.9142, 1))},
        # exact: proven, the reduction under optimizer_details.reduction
        {"kind": "max-coverage", "k": 2, "optimizer": "exact", "target": None, **run,
         **table.plan_fields(plan_doc(0.99459, 0.99460, 2, {"status": "optimal", "proven_optimal": True,
                                                           "matrix": {"rows": 2049, "groups": 69080},
                                                           "reduction": reduction}, stop="max_cameras; optimal"))},
        # a refusal: no plan
        {"kind": "max-coverage", "k": 3, "optimizer": "exact", "target": None, "args": "...", "load_average": 3.0,
         "wall_s": 40.0, "status": "refused", "message": "needs about 16.6 GB | in HiGHS"},
        # min-cameras: one reduction per count, below min_cameras
        {"kind": "min-cameras", "k": 4, "optimizer": "exact", "target": 0.999, **run,
         **table.plan_fields(plan_doc(0.9991, 0.9995, 3, {"status": "optimal", "proven_optimal": False},
                                      min_cameras={"count": 3, "target": 0.999, "proof": "2 cameras: bound 99.8 %",
                                                   "reductions": {"2": reduction, "3": {**reduction, "rows_after": 400}}}))},
        {"kind": "min-cameras", "k": 4, "optimizer": "exact", "target": 0.99, "args": "...", "load_average": 3.0,
         "wall_s": 900.0, "status": "timeout", "message": "killed after the 900 s limit"},
    ]
    return {"xarm7": {"path": "benchmarks/cells/xarm7_wall/cell.toml", "rows": rows,
                      "cold": {**run, "status": "ok", "cache": "miss", "timings_s": {"sight_lines": 12.1}}}}


META = {"command": "benchmarks/exact_table.py --quick", "date": "2026-12-22 08:00 UTC", "commit": "abc1234",
        "dirty": ["core/selection/maxcover.py"], "cpus": 2, "processor": "x86_64", "timeout_s": 300.0,
        "time_limit_s": 30.0}


def table_lines(text, header):
    lines = text.splitlines()
    i = lines.index(header)
    out = []
    for line in lines[i:]:
        if not line.startswith("|"):
            break
        out.append(line)
    return out


def test_plan_fields_read_what_export_writes(table):
    r = table.plan_fields(plan_doc(0.98, 0.99, 2, {"status": "time_limit", "proven_optimal": False,
                                                   "matrix": {"rows": 2050, "groups": 69084}}))
    assert (r["cameras"], r["coverage"], r["upper_bound"], r["proven_optimal"], r["solver_status"]) == \
           (2, 0.98, 0.99, False, "time_limit")
    assert r["bound_gap"] == pytest.approx(0.01)
    assert (r["selection_s"], r["matrix_rows"], r["matrix_groups"], r["reductions"]) == (12.34, 2050, 69084, [])
    # no optimizer details, no bound: blanks, not errors
    r = table.plan_fields({"cameras": [], "coverage": 0.0})
    assert r["upper_bound"] is None and r["bound_gap"] is None and r["proven_optimal"] is None
    # a stop reason that says optimal proves it; one that says "not" does not
    assert table.plan_fields(plan_doc(0.9, 0.95, 1, stop="max_cameras; optimal"))["proven_optimal"] is True
    assert table.plan_fields(plan_doc(0.9, 0.95, 1, stop="not proven optimal"))["proven_optimal"] is None


@pytest.mark.parametrize("where, expect", [
    ({"optimizer_details": {"reduction": {"rows_before": 10, "rows_after": 4, "groups_before": 50, "groups_after": 7}}},
     [(10, 4, 50, 7)]),
    # as core/selection/maxcover.py reports the exact search (optimizer_details.exact_search)
    ({"optimizer_details": {"exact_search": {"method": "branch and bound", "rows_before": 2049, "groups_before": 69080,
                                             "rows_after": 301, "groups_after": 5000, "nodes": 12}}},
     [(2049, 301, 69080, 5000)]),
    ({"optimizer_details": {"exact": {"row_reduction": {"before": {"rows": 10, "groups": 50},
                                                         "after": {"rows": 4, "groups": 7}}}}}, [(10, 4, 50, 7)]),
    ({"optimizer_details": {"reductions": [{"candidates_before": 9, "candidates_after": 3}]}}, [(9, 3, None, None)]),
    ({"upper_bound": {"value": 1.0, "reduction": {"rows_before": 5, "rows_after": 5}}}, [(5, 5, None, None)]),
    ({"optimizer_details": {"status": "optimal"}}, []),
])
def test_reductions_are_found_where_the_optimizer_puts_them(table, where, expect):
    got = table.plan_fields({"coverage": 0.5, **where})["reductions"]
    assert [(g["rows_before"], g["rows_after"], g["groups_before"], g["groups_after"]) for g in got] == expect


def test_markdown_columns(table):
    text = table.markdown(META, cells(table))
    fixed = table_lines(text, table.FIXED_HEADER)
    mins = table_lines(text, table.MIN_HEADER)
    assert len(fixed) == 2 + 3 and len(mins) == 2 + 2
    for block in (fixed, mins):
        assert len({line.count("|") for line in block}) == 1, block   # every row has the header's columns
    cols = [c.strip() for c in table.FIXED_HEADER.strip("|").split("|")]
    row = dict(zip(cols, (c.strip() for c in fixed[3].strip("|").split("|"))))
    assert row["optimizer"] == "exact" and row["coverage %"] == "99.459" and row["bound %"] == "99.460"
    assert row["bound − coverage pp"] == "0.001" and row["proven"] == "yes"
    assert row["rows before → after"] == "2049 → 312" and row["groups before → after"] == "69080 → 5210"
    assert table._pairs({"reductions": [{"rows_before": 2049, "rows_after": None}]}, "rows") == "2049 → n/a"
    greedy = dict(zip(cols, (c.strip() for c in fixed[2].strip("|").split("|"))))
    assert greedy["proven"] == "yes (bound)" and greedy["rows before → after"] == "" and greedy["selection s"] == "12.3"
    refused = dict(zip(cols, (c.strip() for c in fixed[4].strip("|").split("|"))))
    assert refused["coverage %"] == "" and refused["stop / note"].startswith("**refused**") and "/" in refused["stop / note"]
    mcols = [c.strip() for c in table.MIN_HEADER.strip("|").split("|")]
    m = dict(zip(mcols, (c.strip() for c in mins[2].strip("|").split("|"))))
    assert m["min cameras"] == "3" and m["rows before → after"] == "2049 → 312, 2049 → 400"
    assert m["proof / note"] == "2 cameras: bound 99.8 %" and m["set optimal"] == "no (optimal)"
    assert "**timeout**" in mins[3]
    assert "uncommitted changes in core/selection/maxcover.py" in text and "sight lines 12.1 s" in text


def test_failures_and_options(table):
    err = RuntimeError("camplace plan x failed (2): Traceback\ncamplace: error: the programme needs about 16.6 GB\n")
    assert table._failure(err, 900) == {"status": "refused", "exit": 2, "message": "the programme needs about 16.6 GB"}
    assert table._failure(subprocess.TimeoutExpired("camplace", 5), 5.0)["status"] == "timeout"
    assert table._failure(RuntimeError("camplace plan x failed (1): boom"), 9)["status"] == "failed"
    assert table._dirty("M core/a.py\n M core/b.py\n?? core/c.py") == ["core/a.py", "core/b.py", "core/c.py"]
    quick = table.parse_args(["--quick", "--counts", "1"])
    assert (quick.cells, quick.counts, quick.time_limit) == ("xarm7", "1", 30.0)
    assert not quick.out.resolve().is_relative_to(ROOT)           # a smoke run leaves the results alone
    full = table.parse_args([])
    assert (full.counts, full.targets, full.out, full.min_max_cameras) == ("1,2,3,4", "0.99,0.999", table.DEFAULT_OUT, 6)
