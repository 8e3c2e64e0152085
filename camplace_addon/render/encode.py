# SPDX-License-Identifier: GPL-3.0-or-later
"""PNG frames → an H.264 MP4, through Blender's sequencer and its FFmpeg.

:func:`sequence_frames` sets a scene up to encode the frames (the one place that knows how) and
:func:`encode_mp4` renders it.  A real Blender executable encodes in a second Blender process
(factory settings, no add-ons) that runs this very file (``blender -b --python encode.py -- <json>``):
rendering the sequencer inside ``blender --command camplace render --animation`` crashes Blender
4.3.  The bpy module (which has no executable) encodes in a temporary scene of its own.

This file imports nothing of the add-on, only ``bpy`` and the standard library, so that second
Blender can run it by its path.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import bpy

#: Seconds the second Blender may take to encode.
TIMEOUT = 600


def sequence_frames(scene, frames, path, resolution, fps) -> None:
    """Set ``scene`` up to render the PNG ``frames`` (paths, one folder) as an H.264 MP4 at ``path``:
    ``resolution`` (width, height) pixels, ``fps`` frames per second (rounded to a whole number)."""
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = int(resolution[0]), int(resolution[1]), 100
    r.fps, r.fps_base = int(round(fps)), 1.0
    scene.frame_start, scene.frame_end = 1, len(frames)
    sed = scene.sequence_editor_create()
    strips = sed.strips if hasattr(sed, "strips") else sed.sequences   # Blender 5: strips
    strip = strips.new_image("frames", frames[0], 1, 1)
    for f in frames[1:]:
        strip.elements.append(os.path.basename(f))
    strip.frame_final_duration = len(frames)
    if hasattr(r.image_settings, "media_type"):   # Blender 5
        r.image_settings.media_type = "VIDEO"
    r.image_settings.file_format = "FFMPEG"
    r.ffmpeg.format, r.ffmpeg.codec, r.ffmpeg.constant_rate_factor = "MPEG4", "H264", "HIGH"
    r.use_file_extension = False
    r.filepath = path


def blender_executable() -> str | None:
    """The path of the Blender executable running this code, or None (the bpy module)."""
    binary = bpy.app.binary_path
    if binary and os.path.isfile(binary) and os.path.basename(binary).lower().startswith("blender"):
        return binary
    return None


def _written(path) -> bool:
    return os.path.isfile(path) and os.path.getsize(path) > 0


def encode_mp4(frames, path, resolution, fps) -> bool:
    """Encode the PNG ``frames`` to the MP4 ``path`` (replaced when it exists: the caller checked
    that it may be); False when that fails (the frames are kept then)."""
    if os.path.exists(path):
        os.remove(path)
    binary = blender_executable()
    if binary is not None:
        args = json.dumps({"frames": list(frames), "path": path, "resolution": list(resolution), "fps": fps})
        try:
            subprocess.run([binary, "-b", "--factory-startup", "--python-exit-code", "1",
                            "--python", os.path.abspath(__file__), "--", args],
                           capture_output=True, timeout=TIMEOUT, check=False)
        except (OSError, subprocess.TimeoutExpired):
            return False
        return _written(path)
    tmp = bpy.data.scenes.new("CamPlace Render Animation")
    try:
        sequence_frames(tmp, frames, path, resolution, fps)
        bpy.ops.render.render(animation=True, scene=tmp.name)
        return _written(path)
    except (RuntimeError, TypeError, AttributeError):
        return False
    finally:
        bpy.data.scenes.remove(tmp)


def main(argv) -> None:
    """The second Blender's part: encode what the JSON after ``--`` names, in its startup scene."""
    a = json.loads(argv[argv.index("--") + 1])
    scene = bpy.context.scene
    sequence_frames(scene, a["frames"], a["path"], a["resolution"], a["fps"])
    bpy.ops.render.render(animation=True)


if __name__ == "__main__":
    main(sys.argv)
