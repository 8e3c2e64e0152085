"""CamPlace core: importance voxel maps and camera placement for robot work cells.

Pure Python + numpy + embreex (trimesh and yourdfpy for loading). Never imports ``bpy``,
so the same code serves the ``camplace`` command line, the tests and the Blender add-on.
"""

__version__ = "0.1.0"
