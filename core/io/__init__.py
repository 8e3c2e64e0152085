"""Files in and out: ``export`` writes the plan/evaluation documents and arrays as one atomic set
(plan.json, evaluation.json, importance.npz) and reads camera files; ``cache`` is the disk and
memory cache of the geometry-derived state (occupancy, support, sight-line table), the importance
map and the cell's meshes, keyed by what they were computed from."""
