"""Splines of gridded fields and their derivatives (numpy and CasADi alike)."""

import casadi as ca
import numpy as np
import pytest

from dcs_gcs.reconstruct.spline import Spline2D


@pytest.fixture(scope="module")
def spline():
    x, y = np.linspace(0, 2, 41), np.linspace(0, 1, 21)
    X, Y = np.meshgrid(x, y, indexing="ij")
    f = np.stack([np.sin(2 * X) * np.cos(3 * Y), X**3 * Y**2], axis=-1)
    return Spline2D.interpolate(x, y, f)


def test_interpolates_and_differentiates(spline):
    rng = np.random.default_rng(0)
    px, py = rng.uniform(0.1, 1.9, 40), rng.uniform(0.1, 0.9, 40)
    v = spline(px, py)
    np.testing.assert_allclose(v[:, 0], np.sin(2 * px) * np.cos(3 * py), atol=1e-4)
    fx = [2 * np.cos(2 * px) * np.cos(3 * py), 3 * px**2 * py**2]
    fxy = [-6 * np.cos(2 * px) * np.sin(3 * py), 6 * px**2 * py]
    dx, dxy, dyy = spline.derivatives(px, py, ((1, 0), (1, 1), (0, 2)))
    np.testing.assert_allclose(dx, np.column_stack(fx), atol=2e-3)
    np.testing.assert_allclose(dxy, np.column_stack(fxy), atol=2e-2)
    np.testing.assert_allclose(dyy[:, 1], 2 * px**3, atol=1e-8)  # a cubic in x: exact
    # the same as the derivative spline evaluated on its own
    np.testing.assert_allclose(dxy, spline.derivative(1, 1)(px, py), rtol=1e-12)
    # beyond the degree: zero
    assert np.all(spline.derivative(4, 0)(px, py) == 0)


def test_casadi_agrees(spline):
    d = spline.derivative(1, 0)
    fn = d.casadi_function("d", slice(0, 2))
    got = np.asarray(fn(ca.DM([0.7, 0.3]))).ravel()
    np.testing.assert_allclose(got, d(np.array([0.7]), np.array([0.3]))[0], rtol=1e-12)


def test_many_points_are_evaluated_a_chunk_at_a_time_with_the_same_values(spline, monkeypatch):
    from dcs_gcs.reconstruct import spline as module

    rng = np.random.default_rng(1)
    px, py = rng.uniform(0, 2, 500), rng.uniform(0, 1, 500)
    whole = [spline(px, py), *spline.derivatives(px, py, ((1, 0), (0, 1)))]
    _, ncy, nf = spline.coef.shape
    monkeypatch.setattr(module, "EVALUATION_BYTES", 8 * ncy * nf * 7)  # 7 points at a time
    chunked = [spline(px, py), *spline.derivatives(px, py, ((1, 0), (0, 1)))]
    for a, b in zip(chunked, whole, strict=True):
        np.testing.assert_array_equal(a, b)
