"""CamPlace core: importance voxel maps and camera placement for robot work cells.

Pure Python + numpy + embreex (trimesh and yourdfpy for loading). Never imports ``bpy``, so the
same code serves the ``camplace`` command line, the tests and the Blender add-on.

Two planners, each one pipeline: the static cameras of Oščádal et al. 2023 (:mod:`camplace.pipeline`:
``load_cell`` → ``plan_cell`` / ``evaluate_cell`` / ``importance_cell`` / ``cell_info``) and the sensors
on a mobile manipulator of Stähr et al. 2014 (:mod:`camplace.mobile.pipeline`: ``parse_mobile_cell``
→ ``plan_mobile`` / ``evaluate_mobile``). Bad input raises :class:`CellError` (one line naming the
input, the problem and the fix); a progress callback raising :class:`Cancelled` aborts a run.
The names below are loaded on first use, so ``import camplace`` stays cheap.
"""

__version__ = "0.1.0"

#: public name → the module that defines it
_PUBLIC = {
    "CellError": "errors", "Cancelled": "errors",
    "load_cell": "cell.cellfile", "parse_cell": "cell.cellfile",
    "plan_cell": "pipeline", "evaluate_cell": "pipeline", "importance_cell": "pipeline", "cell_info": "pipeline",
    "no_camera_reasons": "pipeline", "plan_files": "pipeline", "evaluation_files": "pipeline",
    "is_mobile_cell": "mobile.cell", "parse_mobile_cell": "mobile.cell",
    "plan_mobile": "mobile.pipeline", "evaluate_mobile": "mobile.pipeline",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'camplace' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{_PUBLIC[name]}"), name)
    globals()[name] = value
    return value
