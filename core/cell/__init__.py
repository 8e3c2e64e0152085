"""The cell: what a robot work cell is made of, and how it is read. ``cellfile`` parses and checks a
``cell.toml`` into a ``CellSpec`` and builds the ``Workcell`` (``workcell``: frozen dataclasses of
meshes per step, mount volumes, access planes, importance and planner settings); ``tables`` is the
strict TOML-table reader both planners' cell files use; ``robot`` loads a URDF with yourdfpy and
samples its work cycle; ``camera`` holds the camera models (the D435 preset) and pose maths."""
