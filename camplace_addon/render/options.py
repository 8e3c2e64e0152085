# SPDX-License-Identifier: GPL-3.0-or-later
"""The inputs of a render: view names, the resolution text, the output file and its default name."""

from __future__ import annotations

import os

import bpy

from ...core.errors import CellError
from . import present

VIEWS = ("auto", "importance", "coverage")


def parse_resolution(text: str):
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise CellError(f"--resolution {text!r}: give WIDTHxHEIGHT, e.g. 960x540") from None
    if w < 4 or h < 4 or w > 8192 or h > 8192:
        raise CellError(f"--resolution {text!r}: width and height must be 4…8192 pixels")
    return w, h



def check_output(path, replace: bool = False, suffix: str = ".png") -> str:
    """The absolute output path; CellError when it is a folder, its folder is missing, or it is an
    existing file that CamPlace did not make: an image is replaced only with ``replace``, any other
    file (a .blend, say) never."""
    path = os.path.abspath(str(path))
    if os.path.isdir(path):
        raise CellError(f"{path} is a folder; give a {suffix} file name")
    if not os.path.isdir(os.path.dirname(path)):
        raise CellError(f"{path}: the folder {os.path.dirname(path)} does not exist")
    if os.path.exists(path) and not present.is_camplace_file(path):
        if not present.is_image_file(path):
            raise CellError(f"{path} exists and is not an image; refusing to write over it — choose a new {suffix} name")
        if not replace:
            raise CellError(f"{path} is an image CamPlace did not make; choose a new name, or confirm replacing it "
                            "('Replace Existing Image' in the file browser, --replace on the command line)")
    return path


def default_image_path(view: str, ext: str = ".png") -> str:
    """A new ``<blend name>_<view><ext>`` beside the .blend (``untitled_<view><ext>`` when unsaved),
    numbered ``_2``, ``_3``… when that name is taken."""
    blend = bpy.data.filepath
    folder, stem = (os.path.dirname(blend), os.path.splitext(os.path.basename(blend))[0]) if blend else ("", "untitled")
    base = os.path.join(folder, f"{stem}_{view}")
    path, k = base + ext, 2
    while os.path.exists(path):
        path, k = f"{base}_{k}{ext}", k + 1
    return path

