"""What a camera can see (the sensor model). ``method`` is the visibility-method interface and the
built-in ``embree``/``voxel``/``paper`` methods; ``sight_lines`` traces the candidates' sight-line
table against the ``obstacles`` (the static scene and the hazard at each step); ``paper`` is the
paper's per-pixel voxel traversal, the reference; ``distributed`` traces and scores on a Dask
cluster with the same results."""
