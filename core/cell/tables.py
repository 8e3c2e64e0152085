"""The strict reader every cell-file parser shares: TOML tables read key by key, and ``[[static]]`` obstacles.

:class:`Table` reads one TOML table; each accessor validates its key (type, range, choices) and
:meth:`Table.done` refuses any key that was never read, so a typo is an error, never silently
ignored. :func:`read_toml` turns a missing, unreadable or malformed file into one line naming the
file and the fix. :func:`read_static` / :func:`static_mesh` read the ``[[static]]`` obstacles that
both the static cells (:mod:`camplace.cell.cellfile`) and the mobile-manipulator cells
(:mod:`camplace.mobile.cell`) allow.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CellError
from ..geometry.transforms import apply, pose_matrix
from .robot import read_mesh
from .workcell import TriMesh

__all__ = ["MAX_COORDINATE", "StaticSpec", "Table", "box_mesh", "is_real", "read_static", "read_toml", "short",
           "static_mesh"]

#: Largest |coordinate| (m) a position in a cell file may have: a work cell spans metres, and
#: beyond this the geometry arithmetic (squares of distances, FK products) loses all precision.
MAX_COORDINATE = 1.0e6


def is_real(v) -> bool:
    """Whether ``v`` is a finite int or float (a TOML bool is not a number)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Table:
    """A TOML table read key by key; :meth:`done` rejects whatever was not read.

    Every accessor records the key as read and raises :class:`CellError` naming the dotted key
    (``robot.step``), the value and what is allowed; ``where`` is this table's dotted name ('' at
    the top level)."""

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise CellError(f"{where or 'top level'} = {short(data)}: expected a table ([{where}] or {{ key = value }}), "
                            f"got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def _k(self, key) -> str:
        """The dotted name of ``key`` for messages: ``robot.step``, or ``name`` at the top level."""
        return f"{self.where}.{key}" if self.where else key

    def _get(self, key, default, required):
        self.used.add(key)
        if key not in self.data:
            if required:
                raise CellError(f"{self._k(key)}: missing; add it to the cell file")
            return default
        return self.data[key]

    def number(self, key, default=None, required=False, positive=False, minimum=None):
        value = self._get(key, default, required)
        if value is None:
            return None
        if not is_real(value):
            raise CellError(f"{self._k(key)} = {short(value)}: must be a finite number")
        if positive and value <= 0:
            raise CellError(f"{self._k(key)} = {value}: must be > 0")
        if minimum is not None and value < minimum:
            raise CellError(f"{self._k(key)} = {value}: must be >= {minimum}")
        return float(value)

    def integer(self, key, default=None, required=False, minimum=None):
        value = self._get(key, default, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise CellError(f"{self._k(key)} = {short(value)}: must be a whole number")
        if minimum is not None and value < minimum:
            raise CellError(f"{self._k(key)} = {value}: must be >= {minimum}")
        return int(value)

    def string(self, key, default=None, required=False, choices=None, nonempty=False):
        value = self._get(key, default, required)
        if value is None:
            return None
        if not isinstance(value, str):
            raise CellError(f"{self._k(key)} = {short(value)}: must be a string")
        if choices and value not in choices:
            raise CellError(f"{self._k(key)} = {short(value)}: use one of {list(choices)}")
        if nonempty and not value.strip():
            raise CellError(f"{self._k(key)} = {value!r}: must not be empty")
        return value

    def vector(self, key, default=None, required=False, length=3, bound=MAX_COORDINATE):
        """A list of ``length`` finite numbers, each within ±``bound``."""
        if key not in self.data:
            self._get(key, default, required)
            return default
        value = self._get(key, default, required)
        if not isinstance(value, list) or len(value) != length or not all(is_real(v) for v in value):
            raise CellError(f"{self._k(key)} = {short(value)}: must be a list of {length} finite numbers")
        if bound is not None and any(abs(v) > bound for v in value):
            raise CellError(f"{self._k(key)} = {short(value)}: values beyond ±{bound:g} are not plausible for a work cell; "
                            f"check the units (metres, degrees)")
        return tuple(float(v) for v in value)

    def strings(self, key, default=()):
        value = self._get(key, default, False)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
            raise CellError(f"{self._k(key)} = {short(value)}: must be a list of non-empty strings")
        return tuple(value)

    def table(self, key, required=False):
        value = self._get(key, None, required)
        return None if value is None else Table(value, f"{self._k(key)}" if self.where else key)

    def tables(self, key):
        value = self._get(key, [], False)
        prefix = f"{self._k(key)}" if self.where else key
        if not isinstance(value, list):
            raise CellError(f"{prefix} = {short(value)}: must be an array of tables ([[{prefix}]])")
        return [Table(v, f"{prefix}[{i}]") for i, v in enumerate(value)]

    def raw(self, key, default=None):
        return self._get(key, default, False)

    def done(self):
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = self.where or "top level"
            raise CellError(f"{where}: unknown key(s) {short(unknown)}; check the spelling (allowed: {sorted(self.used)})")


def short(value, limit: int = 80) -> str:
    """``repr`` of a value for a one-line message, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def read_toml(path: Path) -> dict:
    """Parse a TOML file; CellError naming the file and line when it is missing or malformed."""
    if path.is_dir():
        raise CellError(f"{path}: is a folder, not a cell file; give the path to a cell.toml")
    if not path.is_file():
        raise CellError(f"{path}: no such cell file; give the path to a cell.toml")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CellError(f"{path}: cannot be read ({exc.strerror or exc}); check its permissions") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CellError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                        f"save the cell file as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CellError(f"{path}: malformed TOML ({' '.join(str(exc).split())}); fix the syntax there") from None


@dataclass(frozen=True)
class StaticSpec:
    """A static obstacle as read from the file: a ``box`` (world ``min``/``max``) or a ``mesh``
    (``file`` relative to the cell file, ``scale``, ``position`` m, ``rpy`` rad)."""

    name: str
    shape: str
    min: tuple = ()
    max: tuple = ()
    file: str = ""
    scale: float = 1.0
    position: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    where: str = "static"


def box_mesh(name, lo, hi) -> TriMesh:
    """An axis-aligned box from corner ``lo`` to corner ``hi`` (m) as a closed triangle mesh."""
    import trimesh

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if np.any(hi <= lo):
        raise CellError(f"static {name!r}: max {hi.tolist()} must exceed min {lo.tolist()} on every axis")
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2)
    return TriMesh(name, np.asarray(box.vertices, float), np.asarray(box.faces, np.int64))


def read_static(t: Table) -> StaticSpec:
    """One ``[[static]]`` obstacle table: a ``box`` (``min``/``max``, m) or a ``mesh`` (``file``, ``scale``,
    ``position`` m, ``rpy_deg`` read as radians); nothing is loaded."""
    name = t.string("name", required=True, nonempty=True)
    shape = t.string("shape", "box", choices=("box", "mesh"))
    if shape == "box":
        lo, hi = t.vector("min", required=True), t.vector("max", required=True)
        if any(h <= l for l, h in zip(lo, hi)):
            raise CellError(f"{t.where} ({name!r}): max {list(hi)} must exceed min {list(lo)} on every axis; swap or fix the corners")
        spec = StaticSpec(name, shape, min=lo, max=hi, where=t.where)
    else:
        spec = StaticSpec(name, shape, file=t.string("file", required=True, nonempty=True),
                          scale=t.number("scale", 1.0, positive=True),
                          position=t.vector("position", (0.0, 0.0, 0.0)),
                          rpy=tuple(math.radians(v) for v in t.vector("rpy_deg", (0.0, 0.0, 0.0))), where=t.where)
        if spec.scale > MAX_COORDINATE:
            raise CellError(f"{t.where}.scale = {spec.scale:g}: not plausible; check the units")
    t.done()
    return spec


def static_mesh(spec: StaticSpec, base: Path) -> TriMesh:
    """The obstacle's triangles in the world frame (m); a mesh file is read relative to ``base``."""
    if spec.shape == "box":
        return box_mesh(spec.name, spec.min, spec.max)
    tm = read_mesh(spec.file, base, f"{spec.where}.file")
    tm.apply_scale(spec.scale)
    matrix = pose_matrix(spec.position, spec.rpy)
    return TriMesh(spec.name, apply(matrix, np.asarray(tm.vertices, float)), np.asarray(tm.faces, np.int64))
