# SPDX-License-Identifier: GPL-3.0-or-later
"""The image overlay: title, step, coverage figures, legend and camera labels drawn onto a render
(:mod:`.present` has the drawing primitives)."""

from __future__ import annotations

import numpy as np

import bpy
from mathutils import Vector

from . import present
from ..scene.colours import COVERED, UNCOVERED, camera_colour, importance_colours


def read_png(path):
    """(rows, cols, 4) float straight-alpha pixels of a PNG, top row first."""
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]


def project(scene, cam, location):
    from bpy_extras.object_utils import world_to_camera_view
    v = world_to_camera_view(scene, cam, Vector(tuple(location)))
    return v.x, 1.0 - v.y, v.z


def draw_overlay(img, setup, data, step, times, period, names, cams_2d):
    """Title, step, figures, legend and camera labels drawn onto ``img`` (display values);
    ``cams_2d``: (camera index, name, x, y pixels) of the result cameras in view."""
    rows, cols = img.shape[:2]
    unit = rows / 540.0
    big, text, small = max(12, 22 * unit), max(12, 15 * unit), max(12, 12 * unit)
    margin = int(14 * unit)
    if setup.view == "coverage":
        n = len(data.cameras)
        title = (f"{setup.cell_name}: {n} camera{'s cover' if n != 1 else ' covers'} {100 * data.coverage:.1f} % "
                 "of the importance over the cycle")
    else:
        title = f"{setup.cell_name}: where the robot can hit a person (importance)"
    present.fill_rect(img, 0, 0, cols, present.line_height(big, True) + present.line_height(small) + 2 * margin // 2 + 6,
                      (0.0, 0.0, 0.0), 0.45)
    y = margin // 2
    present.draw_text(img, margin, y, title, big, (1, 1, 1), bold=True)
    y += present.line_height(big, True)
    sub = f"step {step + 1} of {len(times)}  (t = {times[step]:.2f} s of the {period:.2f} s cycle)"
    present.draw_text(img, margin, y, sub + "   ·   CamPlace", small, (0.85, 0.85, 0.85))
    if cols < 600 or rows < 300:   # too small for a legend to read: title and labels only
        for i, name, x, y in cams_2d:
            if 0 <= x < cols and 0 <= y < rows:
                present.label(img, int(x), int(y), short_name(name), present.srgb(camera_colour(i)), small)
        return
    x_leg = int(cols * 0.70) + margin
    y_leg = int(rows * 0.14) + margin
    width = cols - x_leg - margin
    if setup.view == "coverage":
        rows_ = [(present.srgb(COVERED), "covered: seen by a camera"), (present.srgb(UNCOVERED), "not covered"),
                 (None, "bigger cube = more important")]
        _, y_leg = present.legend_box(img, x_leg, y_leg, f"At this step: {100 * data.step_coverage[step]:.1f} % seen",
                                      rows_, text, width)
        cam_rows = [(present.srgb(camera_colour(i)), f"{short_name(name)}: +{100 * gain:.1f} % → {100 * cov:.1f} %")
                    for i, (name, gain, cov) in enumerate(data.cameras)]
        present.legend_box(img, x_leg, y_leg + margin, "Cameras (gain → coverage)", cam_rows, text, width)
    else:
        lh = present.line_height(text)
        h = int(rows * 0.32)
        _, y1 = present.legend_box(img, x_leg, y_leg, "Importance", [(None, "")] * int(h / (lh + 2) + 2)
                                    + [(None, "bigger, darker = more important")], text, width)
        band = np.array([present.srgb(c[:3]) for c in importance_colours(np.linspace(0, 1, 32))])
        present.colour_bar(img, x_leg + lh // 2, y_leg + lh + lh // 2 + 4, int(lh * 1.1), h, band,
                           [(1.0, "peak"), (0.5, "25 % of the peak"), (0.0, "low")], small)
        if names:
            cam_rows = [(present.srgb(camera_colour(i)), short_name(name)) for i, name in enumerate(names)]
            present.legend_box(img, x_leg, y1 + margin, "Cameras", cam_rows, text, width)
    for i, name, x, y in cams_2d:
        if 0 <= x < cols and 0 <= y < rows:
            present.label(img, int(x), int(y), short_name(name), present.srgb(camera_colour(i)), small)


def short_name(name: str) -> str:
    return name[len("CamPlace "):] if name.startswith("CamPlace ") else name

