"""The mobile planner on the shared machinery: its memory and time estimates (camplace.budget),
refusals before a stage allocates, ``camplace info``'s estimate lines, the candidate scan in the
disk and memory caches (a re-plan after changing only the search settings skips the scan, a
geometry change or a damaged entry does not), and the plan format's old name still read."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from camplace import budget
from camplace.errors import CellError
from camplace.io.cache import DiskCache, MemoryCache
from camplace.mobile.cell import parse_mobile_cell, parse_mobile_data
from camplace.mobile.pipeline import mobile_counts, plan_mobile, read_sensors

TINY = Path(__file__).parent / "data" / "mobile_tiny" / "cell.toml"


def _counts(**kw):
    base = dict(cells=1000, robot_states=2, groups=1, configurations=3, human_bits=30, positions=10, orientations=4,
                bundle_resolution=8, max_sensors=1, hfov_deg=90.0, vfov_deg=90.0, threads=1)
    base.update(kw)
    return budget.MobileCounts(**base)


# ----------------------------------------------------------------------------- budget
def test_the_scan_time_is_rays_and_cell_work_per_position():
    c = _counts()
    per_group = 6 * 8 ** 2 * budget.BUNDLE_CAST_SHARE / budget.RAYS_PER_SECOND + 1000 * budget.MOBILE_CELL_SECONDS
    per_config = 1000 * budget.MOBILE_CONFIG_CELL_SECONDS
    assert budget.mobile_scan_seconds(c) == pytest.approx(10 * (per_group + 3 * per_config), rel=1e-12)
    # Threads divide it; a second robot geometry adds one more bundle per position.
    assert budget.mobile_scan_seconds(replace(c, threads=4)) == pytest.approx(budget.mobile_scan_seconds(c) / 4)
    two = budget.mobile_scan_seconds(replace(c, groups=2)) - budget.mobile_scan_seconds(c)
    assert two == pytest.approx(10 * per_group, rel=1e-12)
    # The case: the sample cell's positions at 1 cm spacing (x 3.65²) and a 1024 bundle
    # is hours of scanning, where the sample cell itself is under a minute.
    sample = _counts(cells=131072, robot_states=1, configurations=1, human_bits=96, positions=2515,
                     orientations=420, bundle_resolution=128, threads=2)
    assert 20 < budget.mobile_scan_seconds(sample) < 90
    fine = replace(sample, positions=int(2515 * 3.65 ** 2), bundle_resolution=1024)
    assert budget.mobile_scan_seconds(fine) > 3600


def test_a_frustum_of_90_by_90_degrees_sees_a_sixth_of_the_bundle():
    # A cube face: solid angle 4π/6.
    assert budget._view_share(90.0, 90.0) == pytest.approx(1 / 6, rel=1e-12)
    assert budget._view_share(30.0, 40.0) < budget._view_share(60.0, 40.0) < 1 / 6


def test_the_kept_bits_and_free_areas_are_what_several_sensors_cost():
    one, three = budget.mobile_memory(_counts()), budget.mobile_memory(_counts(max_sensors=3))
    assert one["robot states"] == three["robot states"]
    poses, bits, n, cfgs, pos = 40, 30, 1000, 3, 10
    kept = poses * ((bits + 7) // 8) + pos * (bits * 16 + cfgs * (n // 8 + 1))
    assert three["scan"] - one["scan"] == kept
    # The search holds what the scan kept (not its work arrays) and unpacks every pose's bits,
    # keeping recent positions' exact sets; one sensor needs only a score per pose.
    work = 1000 * budget.MOBILE_CELL_WORK_BYTES + 6 * 8 ** 2 * budget.MOBILE_BIN_WORK_BYTES
    assert three["search"] == three["scan"] - work + poses * bits + pos * (cfgs * n + n * 8)
    assert one["search"] == one["scan"] - work + poses * 8
    assert budget.mobile_peak_bytes(_counts(max_sensors=3)) == max(three.values())


def test_a_stage_over_the_limit_is_refused_with_one_line_naming_it_and_the_fix():
    c = _counts(cells=10 ** 6, positions=10 ** 5, orientations=1000, human_bits=10 ** 4, max_sensors=3)
    need = budget.mobile_memory(c)["search"]
    with pytest.raises(CellError) as err:
        budget.check_mobile_stage("search", c, need / 1e9 * 0.99)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("search stage: estimated peak memory")
    assert f"{need / 1e9:.3g} GB" in msg and "sensors.max_sensors = 1" in msg and "planner.memory_limit_gb" in msg
    assert budget.check_mobile_stage("search", c, need / 1e9 * 1.01) == need


def test_human_cells_estimate_of_the_sample_figure():
    from camplace.mobile.human import HumanSpec, body

    volume = sum(math.pi * c.radius ** 2 * (c.z1 - c.z0) for c in body(HumanSpec(), (0.0, 0.0, 0.0)))
    # The sample cell's 9.375 cm cells: the placed figure fills 96 of them.
    est = budget.human_cells_estimate(volume, 0.09375)
    assert 70 <= est <= 130
    assert budget.human_cells_estimate(1.0, 0.5) == 8


# ----------------------------------------------------------------------------- refusals in a plan
def test_a_plan_over_the_memory_limit_is_refused_before_the_robot_states():
    data = tomllib.loads(TINY.read_text())
    data["planner"]["memory_limit_gb"] = 0.01
    spec = parse_mobile_data(data, TINY)
    stages = []
    with pytest.raises(CellError, match=r"^robot states stage: estimated peak memory .* above the memory limit of "
                                        r"0\.01 GB"):
        plan_mobile(spec, progress=lambda s, d, t: stages.append(s))
    assert stages == []                        # refused before the first state was built


def test_a_scan_over_the_memory_limit_is_refused_before_any_ray_is_cast():
    from camplace.mobile.mounts import candidates
    from camplace.mobile.robot import load_robot

    data = tomllib.loads(TINY.read_text())
    data["sensors"]["bundle_resolution"] = 1024          # 6.3 M bins: the scan's work arrays
    spec = parse_mobile_data(data, TINY)
    cand = candidates(load_robot(spec.mobile, spec.base_dir), spec.sensors.mount)
    memory = budget.mobile_memory(mobile_counts(spec, cand))
    assert memory["scan"] > 2 * memory["robot states"]
    limit = (memory["scan"] + memory["robot states"]) / 2 / 1e9
    stages = []
    with pytest.raises(CellError, match=r"^scan stage: estimated peak memory .*sensors.bundle_resolution"):
        plan_mobile(replace(spec, memory_limit_gb=limit), progress=lambda s, d, t: stages.append(s))
    assert "robot states" in stages and "human visibility" not in stages


def test_info_prints_the_memory_and_time_estimates():
    out = subprocess.run([sys.executable, "-m", "camplace", "info", str(TINY)], check=False, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = {line[:16].strip(): line[16:] for line in out.stdout.splitlines()}
    from camplace.mobile.mounts import candidates
    from camplace.mobile.robot import load_robot

    spec = parse_mobile_cell(TINY)
    counts = mobile_counts(spec, candidates(load_robot(spec.mobile, spec.base_dir), spec.sensors.mount))
    memory = budget.mobile_memory(counts)
    stage = max(memory, key=memory.get)
    assert lines["memory (est.)"].startswith(f"{memory[stage] / 1e9:.2f} GB peak in the {stage} stage (limit 8 GB")
    assert lines["time (est.)"].startswith(f"candidate scan ≈ {budget.mobile_scan_seconds(counts):.0f} s with 1 threads")


# ----------------------------------------------------------------------------- the scan in the caches
def _tiny(**sensors):
    spec = parse_mobile_cell(TINY)
    return replace(spec, sensors=replace(spec.sensors, **sensors)) if sensors else spec


def _scanned(spec, cache):
    stages = []
    run = plan_mobile(spec, progress=lambda s, d, t: stages.append(s), cache=cache)
    return run, "human visibility" in stages


def _outcome(run):
    return (run.poses, run.summary["cost"], [(s.rows, s.cost, s.proven) for s in run.result.per_count],
            run.result.stop, run.weights)


@pytest.mark.parametrize("store", ["disk", "memory"])
def test_a_replan_after_changing_the_search_settings_skips_the_scan(tmp_path, store):
    cache = DiskCache(tmp_path / "cache") if store == "disk" else MemoryCache()
    first, scanned = _scanned(_tiny(), cache)
    assert scanned and not first.scan_cached
    if store == "disk":
        assert len(list((tmp_path / "cache").glob("*.mobile.npz"))) == 1
    changed = _tiny(max_sensors=2, w_fa=0.5, time_limit=60.0)
    again, scanned = _scanned(replace(changed, threads=2), cache)
    assert again.scan_cached and not scanned
    fresh = plan_mobile(changed)                      # the same plan without a cache
    assert _outcome(again) == _outcome(fresh)
    assert np.array_equal(again.table.hs, fresh.table.hs) and np.array_equal(again.table.hv_bits, fresh.table.hv_bits)
    # The entry has the bits, so a single-sensor plan is served by it too.
    single, scanned = _scanned(_tiny(max_sensors=1), cache)
    assert single.scan_cached and not scanned
    assert _outcome(single) == _outcome(plan_mobile(_tiny(max_sensors=1)))
    # Anything the scan depends on is a different entry.
    other, scanned = _scanned(_tiny(d_max=5.0), cache)
    assert scanned and not other.scan_cached


def test_an_entry_without_the_bits_does_not_serve_several_sensors(tmp_path):
    cache = DiskCache(tmp_path / "cache")
    assert _scanned(_tiny(max_sensors=1), cache)[1]
    multi, scanned = _scanned(_tiny(max_sensors=3), cache)
    assert scanned and not multi.scan_cached          # scanned again, with the bits, and stored in its place
    assert len(list((tmp_path / "cache").glob("*.mobile.npz"))) == 1
    assert _scanned(_tiny(max_sensors=1), cache)[0].scan_cached


def test_a_damaged_disk_entry_is_a_miss(tmp_path):
    cache = DiskCache(tmp_path / "cache")
    first, _ = _scanned(_tiny(), cache)
    (entry,) = (tmp_path / "cache").glob("*.mobile.npz")
    raw = bytearray(entry.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    entry.write_bytes(bytes(raw))
    again, scanned = _scanned(_tiny(), DiskCache(tmp_path / "cache"))
    assert scanned and not again.scan_cached and _outcome(again) == _outcome(first)


# ----------------------------------------------------------------------------- formats
def test_plans_in_the_old_format_name_are_still_read_as_sensors(tmp_path):
    run = plan_mobile(_tiny(max_sensors=1))
    from camplace.mobile.pipeline import plan_document

    doc = plan_document(run)
    assert doc["format"] == "camplace.mobile-plan/1"
    new = tmp_path / "new.json"
    new.write_text(json.dumps(doc))
    old = tmp_path / "old.json"
    old.write_text(json.dumps(dict(doc, format="camplace-mobile-plan/1")))
    a, b = read_sensors(new), read_sensors(old)
    assert len(a) == len(b) == 1 and a[0][0] == b[0][0]
    assert np.array_equal(a[0][1], b[0][1]) and np.array_equal(a[0][2], b[0][2])
    other = tmp_path / "static.json"
    other.write_text(json.dumps(dict(doc, format="camplace.plan/1")))
    with pytest.raises(CellError, match="not a mobile plan"):
        read_sensors(other)


# ----------------------------------------------------------------------------- cancelling the search
def test_the_sensor_search_reports_progress_from_inside_and_can_be_cancelled():
    from camplace.errors import Cancelled
    from camplace.mobile.search import plan_sensors

    # 40 poses, each seeing 3 of 60 human cells at random: C(40, 3) = 9880 triples, enumerated.
    rng = np.random.default_rng(7)
    hv = np.zeros((40, 60), bool)
    for r in range(40):
        hv[r, rng.choice(60, 3, replace=False)] = True
    fa = rng.random(40)
    from camplace.mobile.search import SearchInput

    inp = SearchInput(hv, np.ones(60), fa, lambda rows: float(fa[list(rows)].sum()), 1000.0, 1.0, 100.0)
    calls = []
    plain = plan_sensors(inp, 3)
    reported = plan_sensors(inp, 3, progress=lambda s, d, t: calls.append((s, d, t)))
    assert [(x.rows, x.cost) for x in reported.per_count] == [(x.rows, x.cost) for x in plain.per_count]
    assert calls[0] == ("sensor search", 0, 3) and calls[-1] == ("sensor search", 3, 3)

    # Esc while the count-3 enumeration runs: the second report of count 3 comes from inside it
    # (the first is the count's start), and raising there stops the search.
    import time

    seen = []

    def cancel_inside(stage, done, total):
        seen.append(done)
        if done == 2:
            time.sleep(0.11)                       # so the search's next tick reports
            if seen.count(2) == 2:
                raise Cancelled("test")

    with pytest.raises(Cancelled):
        plan_sensors(inp, 3, progress=cancel_inside)
    assert seen.count(2) == 2 and 3 not in seen


def test_a_long_scan_is_announced_before_it_starts_and_a_cached_one_is_not(tmp_path, monkeypatch):
    import camplace.mobile.pipeline as mp

    lines = []
    cache = MemoryCache()
    plan_mobile(_tiny(), cache=cache, notice=lines.append)
    assert lines == []                                   # the tiny scan is estimated far below the threshold
    monkeypatch.setattr(mp, "NOTICE_SECONDS", 0.0)
    plan_mobile(_tiny(), cache=cache, notice=lines.append)
    assert lines == []                                   # served by the cache: nothing scans
    plan_mobile(_tiny(d_max=5.0), cache=cache, notice=lines.append)
    assert len(lines) == 1 and "is estimated at" in lines[0] and "configurations" in lines[0]
