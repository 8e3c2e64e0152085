# SPDX-License-Identifier: GPL-3.0-or-later
"""Time a re-plan kept in memory and a live-coverage update on a cell, inside the bpy module.

Run with the bpy venv (the extension zip of dist/ is installed into a temporary HOME, as the
tests do), or in a real Blender where the extension is installed (scripts/live_profile_real.sh
does that in the Blender 4.3 chroot)::

    ROS_PACKAGE_PATH=.venv/lib/python3.11/site-packages/cmeel.prefix/share \
        .venv-bpy/bin/python scripts/live_profile.py [sample_scenes/ur3_cell/cell.toml] [--profile]
    blender -b --python scripts/live_profile.py -- [CELL]

Prints the first plan's time, then for a camera-count change and an importance change the
re-plan's wall and CPU seconds with the add-on's stages (extract, pipeline, write), and the
latency of a live-coverage update after a camera move.  ``--profile`` adds the top of a cProfile
of one re-plan.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _isolated_bpy():
    home = tempfile.mkdtemp(prefix="camplace-live-profile-")
    os.environ.update(HOME=home, XDG_CONFIG_HOME=f"{home}/.config", XDG_CACHE_HOME=f"{home}/.cache",
                      XDG_DATA_HOME=f"{home}/.local/share")
    import bpy
    return bpy, home


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv):
    cell = Path(next((a for a in argv if not a.startswith("--")), REPO / "sample_scenes/ur3_cell/cell.toml"))
    profile = "--profile" in argv
    inside_blender = "bpy" in sys.modules   # run by a real Blender with the extension installed
    if inside_blender:
        import bpy
        home = None
    else:
        bpy, home = _isolated_bpy()
    try:
        if not inside_blender:
            sys.path.insert(0, str(REPO))
            from tests.blender.helpers import ensure_built_zip   # rebuilt when older than its sources
            zip_path = ensure_built_zip("linux-x64")
            sys.path[:] = [p for p in sys.path if os.path.realpath(p or ".") != str(REPO)]
            assert bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                            enable_on_install=True) == {"FINISHED"}
        print(f"Blender {bpy.app.version_string}", flush=True)
        import importlib
        pkg = "bl_ext.user_default.camplace"
        compute = importlib.import_module(f"{pkg}.camplace_addon.compute")
        assert bpy.ops.camplace.import_cell(filepath=str(cell)) == {"FINISHED"}
        scene = bpy.context.scene
        _, w, c = _timed(lambda: bpy.ops.camplace.plan())
        print(f"first plan: {w:.2f} s wall, {c:.2f} s CPU")
        for label, change in (("camera count", lambda s: setattr(s, "max_cameras", s.max_cameras + 1)),
                              ("importance", lambda s: setattr(s, "w_d", s.w_d * 0.9)),
                              ("nothing", lambda s: None)):
            change(scene.camplace)
            _, w, c = _timed(lambda: bpy.ops.camplace.plan())
            timings = getattr(compute, "LAST_TIMINGS", {})   # absent in add-ons before issue 13
            print(f"re-plan after {label} change: {w:.3f} s wall, {c:.3f} s CPU; stages "
                  + ", ".join(f"{k} {v:.3f}" for k, v in timings.items() if isinstance(v, float)))
        if profile:
            import cProfile
            import pstats
            scene.camplace.max_cameras += 1
            extract = importlib.import_module(f"{pkg}.camplace_addon.scene.extract")
            pr = cProfile.Profile()
            pr.enable()
            run = compute.plan(extract.extract_workcell(bpy.context), scene.camplace.optimizer)
            pr.disable()
            print("core timings:", {k: v for k, v in run.plan.timings.items()})
            pstats.Stats(pr).sort_stats("cumulative").print_stats(45)
        try:
            live = importlib.import_module(f"{pkg}.camplace_addon.live")
        except ImportError:   # an add-on before issue 13 (a baseline)
            live = None
        if live is not None:
            scene.camplace.live_coverage = True
            from mathutils import Euler
            cams = importlib.import_module(f"{pkg}.camplace_addon.scene.results").result_cameras(scene)
            bpy.context.view_layer.update()
            live.update(scene)   # the plan's own poses (traced once for each position)
            for k in range(10):
                if k % 2:   # R: turned by 5° about Z
                    q = cams[0].rotation_quaternion.copy()
                    q.rotate(Euler((0.0, 0.0, 0.087)))
                    cams[0].rotation_quaternion = q
                    what = "turn"
                else:       # G: moved by 2 cm
                    cams[0].location.x += 0.02
                    what = "move"
                bpy.context.view_layer.update()
                _, w, c = _timed(lambda: live.update(scene))
                print(f"live update after a {what}: {1000 * w:.1f} ms wall, {1000 * c:.1f} ms CPU; depsgraph "
                      f"change → numbers {1000 * live.STATE.latency:.1f} ms, coverage {100 * live.STATE.coverage:.2f} %")
    finally:
        if home:
            shutil.rmtree(home, ignore_errors=True)


if __name__ == "__main__":
    # inside a real Blender: `blender -b --python scripts/live_profile.py -- [CELL]`
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
