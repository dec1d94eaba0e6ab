"""Frequencies found in coefficients: the greedy periodogram and variable projection."""

import numpy as np
import pytest

from dcs_gcs.reconstruct.frequencies import (
    estimate_frequencies,
    fit_amplitudes,
    frequency_limits,
    harmonic_frequencies,
    residual,
    trig_design,
)

GOLDEN = (1 + 5**0.5) / 2


def _signal(t, omegas, amps, rng, k=4):
    """``k`` coefficient series mixing cosines at ``omegas`` with random phases and shapes."""
    A = np.zeros((k, t.size))
    for w, a in zip(omegas, amps, strict=True):
        shape = rng.standard_normal(k) + 1j * rng.standard_normal(k)
        A += a * np.real(shape[:, None] * np.exp(1j * w * t)[None])
    return A


def test_incommensurate_frequencies_and_harmonics_are_recovered():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 40, 401)
    w0 = 2 * np.pi / 10
    truth = [w0, np.sqrt(2) * w0, GOLDEN * w0, 2 * w0, 3 * w0]  # two harmonics of w0
    A = _signal(t, truth, [1.0, 0.7, 0.5, 0.3, 0.1], rng)
    found = estimate_frequencies(t, A, 5)
    assert found.size == 5
    np.testing.assert_allclose(np.sort(found), np.sort(truth), rtol=1e-6)
    # the strongest first: the order is the greedy order
    assert found[0] == pytest.approx(w0, rel=1e-6)
    # nothing left to explain
    assert np.sum(residual(t, A, found) ** 2) < 1e-12 * np.sum(A**2)


def test_close_frequencies_are_separated_by_joint_refinement():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 60, 601)
    truth = [1.0, 1.15]  # 1.4 resolution widths apart: the periodogram peaks merge
    A = _signal(t, truth, [1.0, 0.8], rng)
    found = estimate_frequencies(t, A, 2)
    np.testing.assert_allclose(np.sort(found), truth, rtol=1e-6)


def test_non_uniform_times_and_noise():
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0, 30, 300))
    A = _signal(t, [0.9, 2.2], [1.0, 0.5], rng) + 0.01 * rng.standard_normal((4, 300))
    found = estimate_frequencies(t, A, 2)
    np.testing.assert_allclose(np.sort(found), [0.9, 2.2], rtol=2e-3)


def test_stops_when_nothing_is_left_and_on_short_records():
    t = np.linspace(0, 20, 201)
    A = np.vstack([np.cos(0.7 * t), np.sin(0.7 * t)])
    assert estimate_frequencies(t, A, 6).size == 1
    assert estimate_frequencies(t[:3], A[:, :3], 2).size == 0


def test_limits_and_design():
    t = np.linspace(0, 10, 101)
    lo, hi = frequency_limits(t)
    assert lo == pytest.approx(2 * np.pi / 10) and hi == pytest.approx(np.pi / 0.1)
    B = trig_design(t, [1.0, 2.0])
    assert B.shape == (101, 5)
    np.testing.assert_allclose(B[:, 0], 1.0)
    np.testing.assert_allclose(B[:, 3], np.cos(2.0 * t))
    A = 2 + 3 * np.cos(t)[None] - np.sin(2 * t)[None]
    C = fit_amplitudes(t, A, [1.0, 2.0])
    np.testing.assert_allclose(C[:, 0], [2, 3, 0, 0, -1], atol=1e-12)


def test_harmonics_of_a_known_period_strongest_first():
    t = np.linspace(0, 20, 401)
    w = 2 * np.pi / 10
    A = np.vstack([np.cos(w * t) + 0.2 * np.sin(3 * w * t), 0.5 * np.cos(2 * w * t + 1)])
    found = harmonic_frequencies(t, A, 10.0, 5)
    np.testing.assert_allclose(found, [w, 2 * w, 3 * w], rtol=1e-12)
