"""The one frame → step mapping (camplace_addon/scene/timeline.py), at and around the step edges.

The mapping is plain arithmetic; it is reached through the installed extension like every add-on
module.  The agreement of the importance display's node graph with it, in Blender, is in
test_voxels.py.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

import bpy

from .helpers import Installed

A = Installed("camplace_addon")

pytestmark = pytest.mark.usefixtures("addon")

# (first frame, frames of the cycle, steps): steps on frames, between frames, several per frame
CYCLES = [(1, 12, 12), (1, 26, 12), (1, 250, 70), (0, 50, 70), (1, 100, 30), (1, 30, 12), (100, 251, 7), (-10, 24, 1), (1, 2400, 300)]


def _exact(frame, first, length, steps) -> int:
    """The step of an integer (or exactly representable) frame by exact rational arithmetic."""
    k = math.floor((Fraction(frame) - Fraction(first)) * steps / Fraction(length))
    return min(max(k, 0), steps - 1)


@pytest.mark.parametrize("first,length,steps", CYCLES)
def test_a_step_frame_belongs_to_its_step_and_the_frame_before_to_the_step_before(first, length, steps):
    line = A.scene.timeline.Timeline(first=first, length=length, steps=steps, fps=24.0)
    frames = line.step_frames()
    assert frames[0] == first and len(frames) == steps
    per = length / steps
    for k, f in enumerate(frames):
        assert line.step_of(f) == k
        assert line.step_of(f + 0.5 * per) == k
        if k:
            assert line.step_of(f - 0.01 * per) == k - 1
    assert line.step_of(first - 5) == 0 and line.step_of(first + length + 5) == steps - 1
    assert line.step_of(first + length - 1e-3) == steps - 1


@pytest.mark.parametrize("first,length,steps", CYCLES)
def test_every_integer_frame_gets_the_exact_step(first, length, steps):
    line = A.scene.timeline.Timeline(first=first, length=length, steps=steps, fps=24.0)
    for f in range(first - 2, first + length + 2):
        assert line.step_of(f) == _exact(f, first, length, steps), f


@pytest.mark.parametrize("first,length,steps", CYCLES)
def test_the_display_graphs_float32_arithmetic_agrees(first, length, steps):
    """The importance display's graph does step_index's operations in float32 (Blender's Math
    nodes): at every integer frame and at every step's own frame it finds the same step."""
    f32 = np.float32
    line = A.scene.timeline.Timeline(first=first, length=length, steps=steps, fps=24.0)
    frames = np.concatenate([np.arange(first - 2, first + length + 2, dtype=float), line.step_frames()])
    q = (frames.astype(f32) - f32(first)) * f32(steps) / f32(length) + f32(A.scene.timeline.EDGE_TOLERANCE)
    graph = np.clip(np.floor(q), 0, steps - 1).astype(int)
    assert graph.tolist() == [line.step_of(f) for f in frames]


def test_the_scenes_timeline_gives_the_sampled_frames_and_times():
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 30
    scene.render.fps, scene.render.fps_base = 30, 1.001   # 29.97 fps
    scene.camplace.steps, scene.camplace.time_offset = 12, 0.5
    line = A.scene.timeline.Timeline.of_scene(scene)
    assert (line.first, line.length, line.steps) == (1, 30, 12)
    np.testing.assert_allclose(line.step_frames()[:3], [1.0, 3.5, 6.0])
    fps = 30 / scene.render.fps_base   # 29.97 as Blender stores fps_base (float32)
    assert fps == pytest.approx(29.97, abs=1e-4)
    assert line.step_times()[2] == pytest.approx(0.5 + 5.0 / fps, abs=1e-12)
    assert line.period == pytest.approx(30 / fps, abs=1e-12)
    frames, times, period = A.scene.extract.cycle_frames(scene)
    np.testing.assert_array_equal(frames, line.step_frames())
    np.testing.assert_array_equal(times, line.step_times())
    # the scene's current frame and subframe: on step 1's frame (3.5) it is step 1, just before it step 0
    scene.frame_set(3, subframe=0.5)
    assert A.scene.extract.step_of_frame(scene) == 1 == A.live.step_of_frame(scene)
    scene.frame_set(3, subframe=0.4)
    assert A.scene.extract.step_of_frame(scene) == 0
