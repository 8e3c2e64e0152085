"""The add-on's user interface: the scene's property group (``props``), the sidebar panels
(``panels``), the operators of the static planner (``ops``) and of the mobile planner (``mobile``).
Operators are thin: they gather inputs, run the core through :mod:`camplace_addon.compute` (on a
worker thread where the work is long) and write the results."""
