"""The camera's quaternion conversions agree with trimesh's (which they replace to keep
trimesh out of a plan's start-up) on random and edge-case rotations."""

import numpy as np
import pytest
from trimesh.transformations import quaternion_from_matrix, quaternion_matrix

from camplace.cell.camera import matrix_to_quaternion, quaternion_to_matrix


def _rotations():
    rng = np.random.default_rng(11)
    out = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for _ in range(200):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q @ np.diag(np.sign(np.diag(r)))
        if np.linalg.det(q) < 0:
            q[:, 0] *= -1
        out.append(q)
    return out


@pytest.mark.parametrize("index", range(204))
def test_matrix_to_quaternion_matches_trimesh(index):
    rot = _rotations()[index]
    m = np.eye(4)
    m[:3, :3] = rot
    ref = quaternion_from_matrix(m)
    ref = ref / np.linalg.norm(ref)
    ref = -ref if ref[0] < 0 else ref
    got = matrix_to_quaternion(rot)
    assert np.allclose(got, ref, atol=1e-15, rtol=0)
    assert got[0] >= 0 and abs(np.linalg.norm(got) - 1.0) < 1e-15
    back = quaternion_to_matrix(got)
    assert np.allclose(back, quaternion_matrix(got)[:3, :3], atol=1e-15, rtol=0)
    assert np.allclose(back, rot, atol=1e-12)


def test_quaternion_to_matrix_normalises():
    q = np.array([2.0, 0.0, 0.0, 2.0])            # 90 degrees about z, not unit length
    assert np.allclose(quaternion_to_matrix(q), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
