"""Choosing cameras among the candidates. ``base`` is the optimizer interface, its options and the
``Plan``; ``greedy`` the paper's greedy selection with devaluation (``paper-greedy``); ``optimizers``
the others (orientation-greedy, lazy-greedy, local-search, anneal, exact) over the ``matrix`` of
pruned candidate poses (``pruning``, ``orientations``), solved by ``maxcover``; ``bounds`` the upper
bounds and robustness figures; ``coverage`` the camera index and coverage (eqs. 6–7); ``registry``
the optimizers by name."""
