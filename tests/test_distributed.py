"""Scale-out on Dask distributed (core/visibility/distributed.py): the same plan as one machine.

One LocalCluster of 2 worker processes (one thread each) serves the module; the cell is the
small arm2 cell (22 candidates, 12 steps), so every check runs in seconds.
"""

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from camplace import pipeline                                        # noqa: E402
from camplace.io.cache import DiskCache                                 # noqa: E402
from camplace.cell.cellfile import load_cell                              # noqa: E402
from camplace.cli import main                                        # noqa: E402
from camplace.visibility.distributed import (DistributedVisibility, _geometry_builds, connect, default_blocks,  # noqa: E402
                                  local_cluster, parse_scheduler, shard_layout)
from camplace.errors import Cancelled, CellError                     # noqa: E402
from camplace.cell.camera import look_at_all                              # noqa: E402
from camplace.selection.orientations import orientation_sets                   # noqa: E402
from camplace.visibility.sight_lines import occlusion_table                     # noqa: E402
from camplace.visibility.method import visibility_method                    # noqa: E402

DATA = Path(__file__).parent / "data"
ARM2 = DATA / "arm2_cell.toml"


@pytest.fixture(scope="module")
def client():
    cluster = local_cluster(2)                      # 2 processes, one thread each
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def cell():
    return load_cell(ARM2, {})


@pytest.fixture(scope="module")
def local_prepared(cell):
    return pipeline.prepare_cell(cell, None)


def _method(client, **kw):
    return DistributedVisibility(client, visibility_method("embree"), **kw)


# --- the layout --------------------------------------------------------------------------------


@pytest.mark.parametrize("n_cand, n_steps, cb, sb", [(22, 12, 5, 7), (22, 12, 1, 1), (7, 3, 10, 10), (1293, 70, 3, 4),
                                                     (5, 1, 2, 3)])
def test_shard_layout_covers_every_pair_once(n_cand, n_steps, cb, sb):
    layout = shard_layout(n_cand, n_steps, cb, sb)
    count = np.zeros((n_cand, n_steps), int)
    for sh in layout:
        assert len(sh.rows) and len(sh.steps)
        assert list(sh.steps) == list(range(sh.steps[0], sh.steps[-1] + 1))      # contiguous
        count[sh.rows.start:sh.rows.stop, list(sh.steps)] += 1
    assert (count == 1).all()
    sizes = {len(sh.rows) for sh in layout}
    assert max(sizes) - min(sizes) <= 1                                            # near-even blocks
    assert len(layout) == min(cb, n_cand) * min(sb, n_steps)


def test_default_blocks_give_every_slot_work():
    assert default_blocks(1293, 70, 2) == (2, 2)
    assert default_blocks(22, 12, 16) == (3, 12)             # 36 tasks: at least two per slot
    cb, sb = default_blocks(3, 2, 8)
    assert cb * sb >= 6 and cb <= 3 and sb <= 2


def test_parse_scheduler():
    assert parse_scheduler("local:3") == ("local", 3)
    assert parse_scheduler("tcp://10.0.0.5:8786") == ("address", "tcp://10.0.0.5:8786")
    assert parse_scheduler("node7:8786") == ("address", "tcp://node7:8786")
    for bad in ("local:0", "local:x", "http://a:1", "nohost", "tcp://a:port"):
        with pytest.raises(CellError, match="--scheduler"):
            parse_scheduler(bad)


# --- the table and the scores ----------------------------------------------------------------


def test_sharded_table_is_the_local_table_and_geometry_is_built_once_per_worker(client, cell, local_prepared):
    support, cand = local_prepared.support, local_prepared.candidates
    # Uneven blocks: 22 rows in 5 blocks, 12 steps in 7 blocks (35 tasks on 2 workers).
    before = sum(client.run(_geometry_builds).values())
    m = _method(client, candidate_blocks=5, step_blocks=7)
    table = m.trace(cell, support, cand, None)
    ref = local_prepared.table
    assert len(table.bits) == len(ref.bits) == support.steps
    for t in range(support.steps):
        assert np.array_equal(table.bits[t], ref.bits[t]), t
    # The same geometry again (another method object): nothing is rebuilt.
    _method(client, candidate_blocks=3, step_blocks=2).trace(cell, support, cand, None)
    built = sum(client.run(_geometry_builds).values()) - before
    assert built <= len(client.nthreads())          # at most once per worker process, not per task
    # A shard on its own is the local table restricted to its steps.
    shard = occlusion_table(cell, support, cand[3:9], 1, None, None, steps=[4, 5])
    assert np.array_equal(shard.bits[1], ref.bits[5][3:9])


@pytest.mark.parametrize("blocks", [(None, None), (4, 5)])
def test_partial_scores_add_up_to_the_one_machine_scores_bit_for_bit(client, cell, local_prepared, blocks):
    p = local_prepared
    base = visibility_method("embree")
    m = _method(client, candidate_blocks=blocks[0], step_blocks=blocks[1])
    table = m.trace(cell, p.support, p.candidates, None)
    weights = p.support.gather(pipeline.importance_for(p).importance).astype(np.float64)
    weights[::3] = 0.0                               # a devalued round: only live pairs count
    # The first half of the steps weighted 1e-12 (about 2^-40) of the second: float64 sums of
    # their float32 terms then round differently in another order of additions, so only the
    # one-machine order (step order) gives its scores.
    scale = np.where(np.arange(p.support.steps) < p.support.steps // 2, 1e-12, 1.0)
    weights *= np.repeat(scale, np.diff(p.support.offsets))
    centre = np.asarray(p.candidates).mean(axis=0) + (0.1, 0.2, -0.8)
    one = [look_at_all(p.candidates, centre)]
    many, _ = orientation_sets(p.candidates, centre, cell.camera)
    for sets in (one, many):
        ref = base.score(cell, p.occupancy, p.support, p.table, None, sets, weights)
        got = m.score(cell, p.occupancy, p.support, table, None, sets, weights)
        assert got.dtype == ref.dtype and np.array_equal(got, ref)
    # A table the workers do not hold (e.g. from the cache) is scattered and scores the same.
    got = m.score(cell, p.occupancy, p.support, p.table, None, one, weights)
    assert np.array_equal(got, base.score(cell, p.occupancy, p.support, p.table, None, one, weights))


# --- plans ------------------------------------------------------------------------------------


def _same_plan(a, b):
    assert [c.candidate for c in a.cameras] == [c.candidate for c in b.cameras]
    assert len(a.cameras) >= 1
    for x, y in zip(a.cameras, b.cameras):
        for field in ("position", "forward", "up"):
            assert np.array_equal(getattr(x.pose, field), getattr(y.pose, field))
        assert abs(x.gain - y.gain) <= 1e-9 and abs(x.coverage - y.coverage) <= 1e-9
    assert abs(a.coverage - b.coverage) <= 1e-9
    assert a.stop_reason == b.stop_reason and a.visibility == b.visibility


@pytest.mark.parametrize("optimizer", ["paper-greedy", "orientation-greedy", "local-search"])
def test_distributed_plan_is_the_one_machine_plan(client, cell, optimizer):
    local = pipeline.plan_cell(cell, optimizer)
    run = pipeline.plan_cell(cell, optimizer, method=_method(client, candidate_blocks=3, step_blocks=5))
    _same_plan(local.plan, run.plan)
    def bound(plan):                                 # the bound, less how long it took
        return {k: v for k, v in (plan.details.get("upper_bound") or {}).items() if k != "seconds"}

    assert bound(local.plan) == bound(run.plan)


def test_voxel_visibility_distributed_is_the_one_machine_plan(client):
    # voxel: the workers build VoxelObstacles from the occupancy the client sends them.
    cell = load_cell(ARM2, {"visibility": "voxel"})
    local = pipeline.plan_cell(cell)
    run = pipeline.plan_cell(cell, method=DistributedVisibility(client, visibility_method("voxel"), step_blocks=3))
    _same_plan(local.plan, run.plan)
    for a, b in zip(local.prepared.table.bits, run.prepared.table.bits):
        assert np.array_equal(a, b)


def test_cache_stores_a_distributed_table_like_a_local_one(client, cell, tmp_path):
    cache = DiskCache(tmp_path / "cache")
    run = pipeline.plan_cell(cell, cache=cache, method=_method(client))
    assert run.prepared.timings["cache"] == "miss"
    local = pipeline.plan_cell(cell, cache=DiskCache(tmp_path / "cache"))      # a fresh process would do this
    assert local.prepared.timings["cache"] == "hit"
    _same_plan(run.plan, local.plan)
    # And a distributed run on a hit scatters the cached table instead of tracing.
    m = _method(client)
    again = pipeline.plan_cell(cell, cache=DiskCache(tmp_path / "cache"), method=m)
    assert again.prepared.timings["cache"] == "hit" and "trace" not in m.timings
    _same_plan(run.plan, again.plan)


def test_cancel_from_progress_cancels_the_cluster_tasks(client, cell, local_prepared):
    def tasks():
        return client.run_on_scheduler(lambda dask_scheduler: sorted(map(str, dask_scheduler.tasks)))

    before = tasks()

    def progress(stage, done, total):
        if stage == "sight lines" and done >= 1:
            raise Cancelled()

    m = _method(client, candidate_blocks=5, step_blocks=6)
    # The exception (and with it the trace's frame and futures) is kept alive, as a long-lived
    # caller's error report may keep it: the tasks must go because they were cancelled, not
    # because their futures were garbage.
    with pytest.raises(Cancelled) as excinfo:
        m.trace(cell, local_prepared.support, local_prepared.candidates, None, progress=progress)
    deadline = time.monotonic() + 10
    while set(tasks()) - set(before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert set(tasks()) - set(before) == set()      # nothing of the cancelled trace is left queued, running or held
    assert excinfo.value is not None


def test_local_workers_keep_glibc_allocator_settings(client):
    # Dask's nanny default MALLOC_TRIM_THRESHOLD_ made the workers' scoring 40 % slower (measured).
    import os

    assert set(client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values()) == {None}


def test_scheduler_without_workers_is_one_clear_error():
    cluster = local_cluster(0)
    try:
        with pytest.raises(CellError, match="no worker"):
            with connect(cluster.scheduler_address, timeout=1):
                pass
    finally:
        cluster.close()


def test_paper_visibility_is_refused(client):
    with pytest.raises(CellError, match="embree or voxel"):
        DistributedVisibility(client, visibility_method("paper"))


# --- the command line -------------------------------------------------------------------------


def _plan_json(path):
    return json.loads((path / "plan.json").read_text())


def test_cli_scheduler_end_to_end(client, tmp_path, capsys):
    address = client.scheduler.address
    assert main(["plan", str(ARM2), "--out", str(tmp_path / "one"), "--no-cache", "--quiet"]) == 0
    assert main(["plan", str(ARM2), "--out", str(tmp_path / "dist"), "--no-cache", "--quiet",
                 "--scheduler", address]) == 0
    one, dist = _plan_json(tmp_path / "one"), _plan_json(tmp_path / "dist")
    assert one["cameras"] and one["cameras"] == dist["cameras"]            # names, poses, gains, coverages
    assert abs(one["coverage"] - dist["coverage"]) <= 1e-9
    assert one["coverage_per_step"] == dist["coverage_per_step"] and one["visibility"] == dist["visibility"]
    assert (tmp_path / "dist" / "importance.npz").is_file()


def test_cli_local_cluster(tmp_path):
    # local:N in a fresh process, as a user runs it (the cluster is started and shut down by it).
    out = tmp_path / "local"
    proc = subprocess.run([sys.executable, "-m", "camplace", "plan", str(ARM2), "--out", str(out), "--no-cache",
                           "--quiet", "--scheduler", "local:2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (out / "plan.json").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    code = main(["plan", str(ARM2), "--out", str(tmp_path / "x"), "--no-cache", "--quiet", "--scheduler", address,
                 "--scheduler-timeout", "1"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and "dask scheduler" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "x" / "plan.json").exists()


@pytest.mark.parametrize("extra, message", [(["--visibility", "paper", "--scheduler", "local:2"], "use embree or voxel"),
                                            (["--scheduler", "local:none"], "local:N needs a number")])
def test_cli_refuses_before_a_cluster_starts(tmp_path, capsys, monkeypatch, extra, message):
    import camplace.visibility.distributed as dist

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started for a run that is refused")

    monkeypatch.setattr(dist, "connect", no_cluster)
    code = main(["plan", str(ARM2), "--out", str(tmp_path / "x"), "--no-cache", "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_core_imports_without_dask_and_names_the_fix(tmp_path):
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
            "import camplace.pipeline, camplace.cli, camplace.visibility.distributed\n"
            "from camplace.visibility.distributed import connect\n"
            "from camplace.errors import CellError\n"
            "try:\n"
            "    connect('local:2').__enter__()\n"
            "except CellError as e:\n"
            "    print(e)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "pip install camplace[distributed]" in proc.stdout
