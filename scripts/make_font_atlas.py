"""Write camplace_addon/render/font_atlas.npz: DejaVu Sans (regular and bold) rasterised at a few pixel sizes.

The presentation images get their title, figures and legend drawn into the rendered PNG with numpy
(camplace_addon/render/present.py): Blender 4.2/4.3 cannot draw text into an image (``blf.bind_imbuf`` came
later, and crashes the bpy 5.0.1 module), and the compositor has no text node.  This development
tool rasterises the glyphs once with Pillow and matplotlib's copy of DejaVu Sans (free licence,
https://dejavu-fonts.github.io/License.html):  ``.venv/bin/python scripts/make_font_atlas.py``.

Per size and weight the atlas holds ``alpha_<w><size>`` (rows × (cell · n_chars) uint8, glyph i in
columns i·cell … (i+1)·cell, its pen origin at column i·cell + PAD, baseline at row ``base``) and
``advance_<w><size>`` (pixels the pen moves after each glyph).
"""

import os
import sys

import numpy as np
from matplotlib import font_manager
from PIL import Image, ImageDraw, ImageFont

CHARS = "".join(chr(c) for c in range(32, 127)) + "–—·×≥≤→°…▲■"
SIZES = (12, 15, 20, 28)
PAD = 2


def rasterise(font_file, size):
    font = ImageFont.truetype(font_file, size)
    ascent, descent = font.getmetrics()
    advances = np.array([font.getlength(ch) for ch in CHARS], np.float32)
    cell = int(np.ceil(advances.max())) + 2 * PAD + 2
    img = Image.new("L", (cell * len(CHARS), ascent + descent + 2), 0)
    draw = ImageDraw.Draw(img)
    for i, ch in enumerate(CHARS):
        draw.text((i * cell + PAD, 1 + ascent), ch, fill=255, font=font, anchor="ls")
    return np.asarray(img, np.uint8), advances, cell, 1 + ascent


def main(out):
    data = {"chars": np.array(list(CHARS)), "sizes": np.asarray(SIZES), "pad": np.int32(PAD)}
    for weight, name in (("r", "DejaVu Sans"), ("b", "DejaVu Sans:bold")):
        font_file = font_manager.findfont(font_manager.FontProperties(
            family="DejaVu Sans", weight="bold" if weight == "b" else "normal"), fallback_to_default=False)
        for size in SIZES:
            alpha, adv, cell, base = rasterise(font_file, size)
            key = f"{weight}{size}"
            data[f"alpha_{key}"], data[f"advance_{key}"] = alpha, adv
            data[f"cell_{key}"], data[f"base_{key}"] = np.int32(cell), np.int32(base)
    np.savez_compressed(out, **data)
    print(out, os.path.getsize(out), "bytes")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else
         os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "camplace_addon", "render", "font_atlas.npz"))
