"""The compiled kernels' small linear algebra against NumPy's."""

from __future__ import annotations

import numpy as np
import pytest

from cosmos.control._linalg import capped_inverse, capped_inverse3


def capped_reference(S, cap):
    """The inverse with every eigenvalue of the result capped at ``cap``, by numpy.linalg.eigh."""
    sigma, V = np.linalg.eigh(S)
    inertia = 1.0 / np.maximum(sigma, 1.0 / cap)
    return (V * inertia) @ V.T, bool(np.any(sigma < 1.0 / cap))


@pytest.mark.parametrize("smallest", [0.5, 1e-2, 4.9e-3, 1e-4, 0.0])
def test_the_3x3_capped_inverse_is_the_eigenvalue_capped_inverse(smallest):
    rng = np.random.default_rng(3)
    cap = 200.0
    for _ in range(50):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        S = R @ np.diag([rng.uniform(0.5, 2.0), rng.uniform(0.05, 1.0), smallest]) @ R.T
        expected, capped = capped_reference(S, cap)
        out3, out = np.empty((3, 3)), np.empty((3, 3))
        assert capped_inverse3(S, cap, out3, np.empty((3, 3)), np.empty((3, 3))) == capped
        assert capped_inverse(S, 3, cap, out) == capped
        assert np.allclose(out3, expected, rtol=1e-9, atol=1e-9 * cap)
        assert np.allclose(out3, out, rtol=1e-9, atol=1e-9 * cap)


@pytest.mark.parametrize("values", [(1.0, 1e-4, 0.0), (1e-3, 1e-3, 1e-3), (0.3, 4e-3, 4e-3 + 1e-12),
                                    (0.3, 0.3, 0.0), (0.3, 5e-3, 0.0)],
                         ids=["two-capped", "all-equal", "close-pair", "double-top", "at-the-cap"])
def test_the_3x3_capped_inverse_holds_with_several_or_close_capped_eigenvalues(values):
    """The one-direction shortcut must not be taken where it would be wrong."""
    rng = np.random.default_rng(5)
    cap = 200.0
    for _ in range(50):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        S = R @ np.diag(values) @ R.T
        expected, capped = capped_reference(S, cap)
        out3 = np.empty((3, 3))
        assert capped_inverse3(S, cap, out3, np.empty((3, 3)), np.empty((3, 3))) == capped
        assert np.allclose(out3, expected, rtol=1e-8, atol=1e-8 * cap)
