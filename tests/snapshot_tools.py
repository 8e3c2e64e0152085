"""What the snapshot tests share: the tolerant comparison of two fingerprints and the store/compare step.

Each snapshot file (tests/test_snapshots.py, tests/test_mobile_snapshots.py) says how close a float
must be by its key (``close(key, stored, actual)``); everything else here is the same for both.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

SNAPSHOTS = Path(__file__).parent / "data" / "snapshots"
UPDATE = os.environ.get("CAMPLACE_UPDATE_SNAPSHOTS") == "1"


def differences(stored, actual, close, path="") -> list:
    """Human-readable differences between a stored and a fresh fingerprint. Floats are compared with
    ``close(key, stored, actual)``; None and booleans, counts and strings must be equal."""
    out = []
    if isinstance(stored, dict) and isinstance(actual, dict):
        for key in sorted(set(stored) | set(actual)):
            if key not in stored or key not in actual:
                out.append(f"{path}{key}: stored {stored.get(key, '<missing>')!r}, now {actual.get(key, '<missing>')!r}")
            else:
                out += differences(stored[key], actual[key], close, f"{path}{key}.")
    elif isinstance(stored, list) and isinstance(actual, list):
        if len(stored) != len(actual):
            out.append(f"{path[:-1]}: stored {len(stored)} entries, now {len(actual)}: {stored!r} → {actual!r}")
        else:
            for i, (a, b) in enumerate(zip(stored, actual)):
                out += differences(a, b, close, f"{path}{i}.")
    elif isinstance(stored, float) or isinstance(actual, float):
        key = path[:-1]
        if isinstance(stored, bool) or isinstance(actual, bool) or stored is None or actual is None:
            ok = stored == actual
        else:
            ok = close(key, stored, actual)
        if not ok:
            out.append(f"{key}: stored {stored!r}, now {actual!r}")
    elif stored != actual:
        out.append(f"{path[:-1]}: stored {stored!r}, now {actual!r}")
    return out


def check_snapshot(name: str, actual: dict, close, regenerate: str) -> dict:
    """Compare ``actual`` with tests/data/snapshots/<name>.json and fail listing the differences
    (with ``regenerate``: how to update it); with CAMPLACE_UPDATE_SNAPSHOTS=1 write it instead.
    Returns the stored fingerprint."""
    path = SNAPSHOTS / f"{name}.json"
    shown = path.relative_to(SNAPSHOTS.parents[1])
    if UPDATE:
        SNAPSHOTS.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(actual, indent=2) + "\n")
        return actual
    if not path.exists():
        pytest.fail(f"no snapshot {shown}; {regenerate}")
    stored = json.loads(path.read_text())
    diff = differences(stored, actual, close)
    if diff:
        pytest.fail(f"{name}: the plan differs from its snapshot {shown}:\n  " + "\n  ".join(diff) + f"\n{regenerate}",
                    pytrace=False)
    return stored
