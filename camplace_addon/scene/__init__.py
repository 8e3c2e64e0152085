"""The Blender scene as the planner sees it and as the results appear in it: ``extract`` reads a
Workcell from the scene (evaluated meshes per frame), ``robot`` imports a URDF and animates its
cycle, ``build`` writes cameras, mount volumes and planes as objects, ``results`` reads and keeps the
plan on the scene, ``voxels`` draws the importance and coverage voxels, ``colours`` is their scale,
``timeline`` maps frames to cycle steps (the one mapping every view uses).  Nothing here imports
the operators or panels of :mod:`camplace_addon.ui`."""
