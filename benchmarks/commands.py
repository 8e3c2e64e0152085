"""Timing one ``camplace`` command in a fresh process, as a user runs it (shared by the benchmarks)."""

from __future__ import annotations

import resource
import subprocess
import sys
import time


def cli_run(args: list, cwd=None, env=None, timeout=None) -> tuple:
    """(wall s, CPU s) of ``python -m camplace ARGS`` in a fresh process: Python start-up and imports
    included, CPU is user + system of the child. ``cwd``/``env``/``timeout`` (s) as for
    :func:`subprocess.run` (past ``timeout`` the child is killed and subprocess.TimeoutExpired
    raised). RuntimeError with the end of stderr when the command fails."""
    args = [str(a) for a in args]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "camplace", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        where = f"{cwd}: " if cwd else ""
        raise RuntimeError(f"{where}camplace {' '.join(args)} failed ({done.returncode}): {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu
