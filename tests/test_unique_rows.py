"""The distinct pair signatures of a candidate matrix (camplace.selection.matrix._unique_rows).

Signatures longer than 8 bytes are grouped by a 64-bit hash and then checked byte for byte;
a collision must fall back to the exact sort. Both paths are compared with np.unique."""

import numpy as np
import pytest

from camplace.selection import matrix


def _check(rows):
    sig, inverse = matrix._unique_rows(rows)
    ref = np.unique(rows, axis=0)
    assert np.array_equal(sig[inverse], rows)               # every row maps to its own signature
    assert len(sig) == len(ref) == len(np.unique(sig, axis=0))


@pytest.mark.parametrize("width", [1, 5, 8, 9, 257])
def test_distinct_rows_like_np_unique(width):
    rng = np.random.default_rng(width)
    base = rng.integers(0, 256, size=(300, width), dtype=np.uint8)
    base[1] = base[0]
    base[2, :] = 0
    _check(base[rng.integers(0, 300, size=5000)])


def test_a_hash_collision_falls_back_to_the_exact_sort(monkeypatch):
    rng = np.random.default_rng(1)
    rows = rng.integers(0, 256, size=(400, 40), dtype=np.uint8)[rng.integers(0, 400, size=3000)]
    real_unique = np.unique

    def colliding(a, *args, **kw):
        # every hash equal: one group, which the byte check must reject
        if a.dtype == np.uint64 and a.ndim == 1 and "axis" not in kw:
            a = np.zeros_like(a)
        return real_unique(a, *args, **kw)

    monkeypatch.setattr(matrix.np, "unique", colliding)
    sig, inverse = matrix._unique_rows(rows)
    assert np.array_equal(sig[inverse], rows)
    assert len(sig) == len(real_unique(rows, axis=0))
