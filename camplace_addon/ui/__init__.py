"""The add-on's user interface: the scene's property group (``props``), the sidebar panels
(``panels``), the operators of the static planner (``ops``) and of the mobile planner (``mobile``).
Operators are thin: they gather inputs, run the core through :mod:`camplace_addon.compute` (on a
worker thread where the work is long: :class:`camplace_addon.jobs.JobOperator`) and write the
results.  ``base`` holds what every module may share (the panel base, the error message); it
imports nothing else of the add-on."""
