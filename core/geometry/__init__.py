"""Geometry shared by every stage: the voxel ``grid``, rigid ``transforms``, the Embree ``rays``
engine, the voxel ``occupancy`` of the moving hazard (velocities included), the ``support`` (the
voxel/step pairs near the hazard that carry importance) and the ``candidates`` (camera positions on
a grid inside each mount volume). Nothing here knows about cameras being chosen."""
