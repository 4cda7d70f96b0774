"""Batched polynomial evaluation against numpy's own (polyval, complex matmul)."""

import numpy as np
import pytest

from hsiloop.polynomial import poly_eval, real_matmul


@pytest.mark.parametrize("width", [1, 2, 3, 7])
def test_poly_eval_at_shared_and_per_row_points_matches_numpy_polyval(width):
    rng = np.random.default_rng(width)
    c = rng.standard_normal((50, width))
    s = 1j * np.linspace(1.0, 40.0, 33) - 0.3
    per_row = s[None, :] + 0.01 * rng.standard_normal((50, 33))
    expected = np.array([np.polyval(row, s) for row in c])
    expected_rows = np.array([np.polyval(row, p) for row, p in zip(c, per_row)])
    # The rounding bound of both: degree * eps * sum_k |c_k| |s|^k (a few eps of that sum at these sizes).
    bound = 4 * width * np.finfo(float).eps * np.abs(c) @ (np.abs(s)[None, :] ** np.arange(width - 1, -1, -1)[:, None])
    assert np.all(np.abs(poly_eval(c, s) - expected) <= bound)
    assert np.allclose(poly_eval(c, per_row), expected_rows, rtol=1e-13, atol=0)


def test_real_matmul_is_numpys_complex_product_with_and_without_out():
    rng = np.random.default_rng(3)
    a = rng.standard_normal((300, 4))
    b = rng.standard_normal((4, 70)) + 1j * rng.standard_normal((4, 70))
    expected = a.astype(complex) @ b
    np.testing.assert_allclose(real_matmul(a, b), expected, rtol=1e-14, atol=1e-14)
    out = np.empty((300, 70), dtype=complex)
    assert real_matmul(a, b, out=out) is out
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)
    # Rows of a broadcast coefficient array, a non-contiguous b and a strided out take numpy's path or the view.
    rows = np.broadcast_to(a[:1], (300, 4))
    np.testing.assert_allclose(real_matmul(rows, b[:, ::2]), rows.astype(complex) @ b[:, ::2], rtol=1e-14)
    strided = np.empty((300, 140), dtype=complex)[:, ::2]
    real_matmul(a, b, out=strided)
    np.testing.assert_allclose(strided, expected, rtol=1e-14, atol=1e-14)
    # Other dtypes are numpy's product itself.
    np.testing.assert_array_equal(real_matmul(a, a.T), a @ a.T)
