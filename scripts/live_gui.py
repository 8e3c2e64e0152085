# SPDX-License-Identifier: GPL-3.0-or-later
"""Live coverage in the real Blender GUI, typed with xdotool — run inside the chroot by
scripts/live_gui.sh (its DISPLAY an Xvfb screen), with the chroot's python3.

    python3 scripts/live_gui.py OUT_DIR CELL.toml

Uses scripts/designer_sequence.py's Session (Blender started with scripts/live_blender.py).
The sequence and its checks:

  1. N, the CamPlace tab; Import Cell; Plan Cameras clicked; Live Coverage switched on: the live
     numbers are the plan's; screenshot 01_live_before.png
  2. the first planned camera selected, G X 0.3 Return: an update came by itself, its
     evaluation ≤ 0.2 s and its change → numbers time ≤ 0.2 s beyond Blender's own main-loop
     stalls (printed: under Xvfb's software OpenGL a viewport redraw takes 0.2-0.3 s here)
  3. R Z 120 Return: another update; screenshot 02_live_after.png (red voxels: what it misses now)
  4. Evaluate Selected (all planned cameras selected, clicked): the evaluation's coverage is the
     live one (to float32)
  5. Ctrl+Z twice (undo the evaluation and the turn): the live numbers follow the camera back
  6. Live Coverage off, G X 0.3 Return: no update
Steps go to OUT_DIR/steps.json; a failed check exits 1 naming the step.
"""

from __future__ import annotations

import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import designer_sequence as ds  # noqa: E402  (the Session, its hands and the checks)

LATENCY_S = 0.2


class Session(ds.Session):
    """designer_sequence's Session with Blender started on scripts/live_blender.py."""

    def __init__(self, out, blend):
        import shutil
        import subprocess

        self.out, self.rpc, self.n, self.steps = out, os.path.join(out, "rpc"), 0, []
        shutil.rmtree(self.rpc, ignore_errors=True)
        os.makedirs(self.rpc)
        self.log = open(os.path.join(out, "gui.log"), "w")
        self.proc = subprocess.Popen(
            ["blender", blend, "--window-geometry", "0", "0", str(ds.WIDTH), str(ds.HEIGHT),
             "--python", os.path.join(HERE, "live_blender.py"), "--", self.rpc],
            stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while not os.path.exists(os.path.join(self.rpc, "ready")):
            self._alive("start")
            if time.monotonic() > deadline:
                raise ds.Failed("Blender's GUI did not get ready in 120 s")
            time.sleep(0.2)
        self.geometry = self.ask("geometry")


def _check_latency(live, step):
    """The add-on's part of the last update within LATENCY_S: its evaluation, and the time from the
    change to the numbers beyond the longest stall of Blender's main loop (the timer runs between
    redraws; under Xvfb's software OpenGL one viewport redraw alone took 0.2-0.3 s here)."""
    ds.check(live["compute_seconds"] <= LATENCY_S, step, f"the live evaluation took {live['compute_seconds']:.3f} s")
    ds.check(live["latency"] - live["max_tick_gap"] <= LATENCY_S, step,
             f"change → numbers {live['latency']:.3f} s, of which at most {live['max_tick_gap']:.3f} s "
             "waiting for Blender's main loop")


def _wait_update(s, before, seconds=3.0):
    """The live state once its update count passed ``before`` (or the last one seen)."""
    deadline = time.monotonic() + seconds
    while True:
        live = s.ask("live")
        if live["updates"] > before or time.monotonic() > deadline:
            return live
        time.sleep(0.05)


def run(out, cell):
    s = Session(out, os.path.join(out, "live.blend"))
    try:
        st = s.state()
        if not st["sidebar_shown"]:
            s.keys("n")
        s.geometry = s.ask("geometry")
        ui, win_h = s.geometry["sidebar"], s.geometry["window"]["height"]
        for dy in range(20, 400, 15):   # the tab strip, clicked down until CamPlace is on top
            if s.state()["sidebar_category"] == "CamPlace":
                break
            s._xdo("mousemove", str(ui["x"] + ui["width"] - 8), str(win_h - (ui["y"] + ui["height"]) + dy), "click", "1")
            time.sleep(0.3)
        ds.check(s.state()["sidebar_category"] == "CamPlace", "sidebar", "not on the CamPlace tab")

        # 1. import, plan, live on
        s.click("camplace.import_cell", exec_=True, filepath=cell)
        t0 = time.monotonic()
        s.click("camplace.plan")
        st = s.state()
        cams = ds.role_objects(st, "RESULT_CAMERA")
        s.record("plan", st, cameras=cams, coverage=st["coverage"], seconds=round(time.monotonic() - t0, 1))
        ds.check(cams, "plan", "no planned cameras")
        s.ask("set_live", on=True)
        live = _wait_update(s, 0)
        s.record("live_on", st, live=live)
        ds.check(live["has_numbers"] and not live["message"], "live_on", f"no live numbers: {live['message']!r}")
        # the plan's poses as Blender holds them (float32 location and quaternion), evaluated with a
        # sight-line trace from each camera position: the plan's own figure to within 1e-3 (UR3:
        # 0.99962 against 0.99971; the exact check against Evaluate is step 4)
        ds.check(abs(live["coverage"] - st["coverage"]) < 1e-3, "live_on",
                 f"live {live['coverage']} is not the plan's {st['coverage']}")
        time.sleep(2.5)   # the sidebar's panels slide into place (slowly under software OpenGL)
        s.screenshot("01_live_before.png")

        # 2. G X 0.3 Return on the first camera
        cam = cams[0]
        s.ask("select", names=[cam])
        n = live["updates"]
        s.keys("g", "x")
        s.type("0.3")
        s.keys("Return")
        moved = _wait_update(s, n)
        st = s.state()
        s.record("move", st, live=moved, location=st["objects"][cam]["location"])
        ds.check(moved["updates"] > n, "move", "no live update after G X 0.3")
        _check_latency(moved, "move")

        # 3. R Z 120 Return
        n = moved["updates"]
        s.keys("r", "z")
        s.type("120")
        s.keys("Return")
        turned = _wait_update(s, n)
        s.record("turn", s.state(), live=turned)
        ds.check(turned["updates"] > n and turned["coverage"] != moved["coverage"], "turn",
                 f"no new numbers after R Z 120 ({turned['coverage']} vs {moved['coverage']})")
        _check_latency(turned, "turn")
        time.sleep(1.0)
        s.screenshot("02_live_after.png")

        # 4. Evaluate Selected: the core's evaluation through the operator
        s.ask("select", names=cams)
        s.click("camplace.evaluate")
        st = s.state()
        s.record("evaluate", st, evaluation=st["evaluation_coverage"], live=turned["coverage"])
        ds.check(st["evaluation"] and abs(st["evaluation_coverage"] - turned["coverage"]) < 1e-6, "evaluate",
                 f"Evaluate gives {st['evaluation_coverage']}, live {turned['coverage']}")

        # 5. Ctrl+Z twice: the evaluation, then the turn; the numbers follow the camera back
        n = s.ask("live")["updates"]
        s.keys("ctrl+z", pause=1.5)
        s.keys("ctrl+z", pause=1.5)
        back = _wait_update(s, n)
        s.record("undo", s.state(), live=back)
        ds.check(abs(back["coverage"] - moved["coverage"]) < 1e-9 and not back["message"], "undo",
                 f"after Ctrl+Z twice the live coverage is {back['coverage']}, the moved camera's was {moved['coverage']}")

        # 6. off: a move changes nothing
        s.ask("set_live", on=False)
        time.sleep(0.3)
        n = s.ask("live")["updates"]
        s.ask("select", names=[cam])
        s.keys("g", "x")
        s.type("0.3")
        s.keys("Return")
        time.sleep(1.0)
        off = s.ask("live")
        s.record("off", s.state(), live=off)
        ds.check(off["updates"] == n, "off", "live coverage updated although switched off")
        return s.steps
    except ds.Failed:
        if s.proc.poll() is None:
            s.screenshot("failed.png")
        raise
    finally:
        print(f"live_gui: Blender exited with {s.quit()}", flush=True)


def main(argv):
    try:
        steps = run(argv[1], argv[2])
    except ds.Failed as exc:
        print(f"live_gui: FAIL: {exc}", flush=True)
        return 1
    for st in steps:
        live = st.get("live")
        if live and st["step"] in ("move", "turn", "undo"):
            print(f"live_gui: {st['step']}: evaluation {1000 * live['compute_seconds']:.1f} ms, change → numbers "
                  f"{1000 * live['latency']:.0f} ms (longest main-loop gap {1000 * live['max_tick_gap']:.0f} ms), "
                  f"coverage {100 * live['coverage']:.2f} %", flush=True)
    print("live_gui: OK", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
