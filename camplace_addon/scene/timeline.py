# SPDX-License-Identifier: GPL-3.0-or-later
"""The cycle on Blender's timeline: the frame each step samples and the step each frame shows.

The scene's cycle runs from ``frame_start`` through ``frame_end`` (``length`` frames) and is cut
into ``steps`` equal steps; step k samples the scene at frame ``first + k · length / steps`` and
stands for the frames from there up to the next step's frame.  A frame exactly on a step's frame
therefore belongs to that step (the one sampled there), not to the step before it.

:meth:`Timeline.step_of` is the one mapping of a frame to its step: the extraction, live coverage,
the importance display (its geometry-nodes graph computes :func:`step_index` with the same
operations in float32) and the renders all use it, so they agree at every step edge.

No ``bpy`` here: the module is plain arithmetic on numbers (frames, seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Steps: a frame this close before a step's frame counts as that step.  The step frames are
#: computed in float64 and may fall between frames (a render of step k sets that subframe); the
#: importance display's graph computes the step in float32, off by up to about
#: 1e-7 · steps · (2 + frame_end / length) steps, which the tolerance covers for cycles of up to
#: 300 steps that start within a few cycle lengths of frame 0 (tests/blender/test_timeline.py).  An integer frame that is not on an edge is at
#: least 1 / length steps away from it, so no integer frame changes step in a cycle under 10 000 frames.
EDGE_TOLERANCE = 1e-4


def step_index(frame: float, first: float, length: float, steps: int) -> int:
    """The step (0 … steps - 1) that ``frame`` shows of a cycle of ``steps`` steps spread over
    ``length`` frames from frame ``first``: ``floor((frame - first) · steps / length + EDGE_TOLERANCE)``,
    clamped to the cycle (frames before it show step 0, frames after it the last step)."""
    k = math.floor((float(frame) - float(first)) * int(steps) / float(length) + EDGE_TOLERANCE)
    return int(min(max(k, 0), int(steps) - 1))


@dataclass(frozen=True)
class Timeline:
    """A cycle of ``steps`` steps over ``length`` frames from frame ``first``, at ``fps`` frames per second."""

    first: int
    length: int
    steps: int
    fps: float
    time_offset: float = 0.0   # s: the time of step 0 in the cell

    @classmethod
    def of_scene(cls, scene) -> "Timeline":
        """The timeline of a Blender scene: its frame range, fps and CamPlace step count and time offset."""
        s = scene.camplace
        return cls(first=int(scene.frame_start), length=int(scene.frame_end - scene.frame_start + 1),
                   steps=int(s.steps), fps=scene.render.fps / scene.render.fps_base,
                   time_offset=float(s.time_offset))

    def step_frames(self) -> np.ndarray:
        """(steps,) the frame each step samples (floats: a step may fall between two frames)."""
        return self.first + np.arange(self.steps) * (self.length / self.steps)

    def step_times(self) -> np.ndarray:
        """(steps,) s: the cell time of each step."""
        return self.time_offset + (self.step_frames() - self.first) / self.fps

    @property
    def period(self) -> float:
        """s: the duration of the cycle."""
        return self.length / self.fps

    def step_of(self, frame: float) -> int:
        """The step ``frame`` (subframes included) shows: :func:`step_index`."""
        return step_index(frame, self.first, self.length, self.steps)
