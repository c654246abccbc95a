"""Property tests on random controllable systems (n <= 12, m <= 4, also p < n)."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg
import scipy.signal
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from flexsat.ea import (
    MissedEigenvalueError,
    SingularOutputError,
    assign,
    condition_number,
    desired_vector,
)

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def systems(draw, max_n: int = 12, max_m: int = 4):
    """A random (A, B, eigenvalues): real and complex stable eigenvalues, distinct."""
    n = draw(st.integers(2, max_n))
    m = draw(st.integers(1, min(max_m, n)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.normal(size=(n, n))
    b = rng.normal(size=(n, m))
    pairs = draw(st.integers(0, n // 2))
    values = list(-rng.uniform(0.5, 5.0, size=n - 2 * pairs))
    for _ in range(pairs):
        z = complex(-rng.uniform(0.5, 5.0), rng.uniform(0.5, 5.0))
        values += [z, z.conjugate()]
    return a, b, np.array(values), rng


def eigenvalue_error_ok(result, targets, a) -> bool:
    """Each target within the result's stated tolerance, checked by numpy's eigvals."""
    values = np.linalg.eigvals(result.closed_loop)
    scale = max(np.linalg.norm(a, 2), np.max(np.abs(targets)))
    floor = np.sqrt(np.finfo(float).eps) * scale
    return all(
        np.min(np.abs(values - lam)) <= result.eigenvalue_rtol * max(abs(lam), floor) * (1 + 1e-9)
        for lam in targets
    )


def closed_loop_misses(a, b, gain, targets, tolerance) -> bool:
    """True when A + B K misses a target by more than ``tolerance`` (relative)."""
    values = np.linalg.eigvals(a + b @ gain)
    return any(np.min(np.abs(values - lam)) > tolerance * abs(lam) for lam in targets)


@SETTINGS
@given(systems(), st.sampled_from(["projection", "robust", "min_gain"]))
def test_state_feedback_assigns_eigenvalues(problem, method):
    a, b, values, _ = problem
    try:
        result = assign(a, b, values, method=method, random_starts=2)
    except SingularOutputError:
        # Documented: C V singular to working precision (single input, clustered eigenvalues).
        assume(False)
    except MissedEigenvalueError as error:
        # Documented: no gain found gives the eigenvalues. It says which, and it is so: with a
        # single input the gain is unique, and scipy's misses them too.
        assert np.max(error.errors) > error.tolerance
        if b.shape[1] == 1:
            expected = -scipy.signal.place_poles(a, b, values).gain_matrix
            assert closed_loop_misses(a, b, expected, values, 1e-2 * error.tolerance)
        assume(False)
    assert np.isrealobj(result.gain)
    assert eigenvalue_error_ok(result, values, a)


@SETTINGS
@given(systems(max_n=8))
def test_robust_no_worse_than_yt(problem):
    a, b, values, _ = problem
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yt = scipy.signal.place_poles(a, b, values, method="YT", maxiter=100)
    _, vectors = np.linalg.eig(a - b @ yt.gain_matrix)
    yt_cond = condition_number(vectors)
    try:
        result = assign(a, b, values, method="robust")
    except SingularOutputError:
        # Documented: refused when even the best V found is singular to working precision.
        assert yt_cond > 1e10
        return
    except MissedEigenvalueError as error:
        # Documented: raised when no gain found places the eigenvalues to tolerance. It is so
        # only where every eigenvector basis is ill-conditioned, YT's too (13 of 3,000 random
        # draws of this strategy, all single-input, YT's condition number 4e8 to 8e10).
        assert np.max(error.errors) > error.tolerance
        assert yt_cond > 1e8
        return
    # The two condition numbers are computed from different eigenvector routines: allow
    # their rounding, which grows with kappa (single-input problems have nothing to optimise).
    # YT places the poles only to its own accuracy (errors of 1e-8 seen), and its eigenvectors
    # are those of the poles it reached: near a close pair they move by about the pole error
    # over the pair's separation, and so does its condition number (a 7-state, 4-input case
    # with two poles 4.7e-4 apart and errors 1.5e-8: YT 5.5e-6 below flexsat, which places the
    # requested poles and starts from YT's eigenvectors projected onto them).
    reached = np.asarray(yt.computed_poles, dtype=complex)
    wanted = np.asarray(values, dtype=complex)
    error = np.max(np.min(np.abs(reached[:, None] - wanted[None, :]), axis=0))
    gaps = np.abs(wanted[:, None] - wanted[None, :]) + np.diag(np.full(wanted.size, np.inf))
    moved = error / max(float(np.min(gaps)), 1e-300)
    assert result.condition_number <= yt_cond * (1 + 1e-6 + 1e-11 * yt_cond + 10 * moved)


@SETTINGS
@given(systems(max_n=6, max_m=1))
def test_single_input_agrees_with_scipy(problem):
    a, b, values, _ = problem
    result = assign(a, b, values)
    assume(result.condition_number < 1e6)
    expected = -scipy.signal.place_poles(a, b, values).gain_matrix
    scale = max(1.0, np.linalg.norm(expected))
    assert np.linalg.norm(result.gain - expected) <= 1e-6 * scale * result.condition_number


@SETTINGS
@given(systems(max_n=10), st.integers(0, 2**32 - 1))
def test_specified_entries_are_the_least_squares_projection(problem, seed):
    # Independent reference: complex null space by scipy, complex least squares on entries
    # specified in both parts (the real fit of (re, im) parts is then the same problem).
    a, b, values, _ = problem
    n = b.shape[0]
    rng = np.random.default_rng(seed)
    lam = values[np.argmax(values.imag)] if np.any(values.imag > 0) else values[0]
    targets = [lam, lam.conjugate()] if lam.imag > 0 else [lam]
    count = int(rng.integers(1, n + 1))
    rows = rng.choice(n, size=count, replace=False)
    want = desired_vector(np.full(n, np.nan), np.full(n, np.nan))
    want[rows] = rng.normal(size=count) + (1j * rng.normal(size=count) if lam.imag else 0)
    null = scipy.linalg.null_space(np.hstack([a - lam * np.eye(n), b]))[:n]
    matrix = null[rows]
    s = np.linalg.svd(matrix, compute_uv=False)
    assume(s[-1] > 1e-3 * s[0])  # well-posed: no rank decision involved
    coef = np.linalg.lstsq(matrix, want[rows], rcond=None)[0]
    expected = matrix @ coef
    desired = np.column_stack([want, want.conj()][: len(targets)])
    result = assign(a, b, targets, desired_vectors=desired, C=None, keep=None)
    got = result.achieved_vectors[rows, 0]
    np.testing.assert_allclose(got, expected, atol=1e-8 * (1 + np.abs(want[rows]).max()))


@SETTINGS
@given(systems(max_n=10), st.data())
def test_output_feedback_assigns_p(problem, data):
    a, b, values, rng = problem
    n, m = b.shape
    p = data.draw(st.integers(1, n - 1)) if n > 1 else 1
    c = rng.normal(size=(p, n))
    # p eigenvalues closed under conjugation: real ones first, then whole pairs.
    real = [v for v in values if v.imag == 0]
    upper = [v for v in values if v.imag > 0]
    chosen: list[complex] = []
    for z in upper:
        if len(chosen) + 2 <= p:
            chosen += [z, z.conjugate()]
    chosen += real[: p - len(chosen)]
    assume(len(chosen) > 0)
    try:
        result = assign(a, b, chosen, C=c)
    except MissedEigenvalueError as error:
        assert np.max(error.errors) > error.tolerance
        assume(False)
    assert result.gain.shape == (m, p)
    assert result.other_eigenvalues.size == n - len(chosen)
    assert eigenvalue_error_ok(result, chosen, a)


@SETTINGS
@given(st.integers(2, 4), st.integers(2, 4), st.integers(0, 2**32 - 1))
def test_two_step_assigns_m_plus_p_minus_one(m, p, seed):
    rng = np.random.default_rng(seed)
    n = m + p + int(rng.integers(0, 4))
    a, b, c = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=(p, n))
    k = m + p - 1
    values = list(-rng.uniform(0.5, 5.0, size=k % 2 + 2 * (k // 4)))
    while len(values) < k:
        z = complex(-rng.uniform(0.5, 5.0), rng.uniform(0.5, 5.0))
        values += [z, z.conjugate()]
    try:
        result = assign(a, b, values, C=c)
    except SingularOutputError:
        assume(False)
    except MissedEigenvalueError as error:
        assert np.max(error.errors) > error.tolerance
        assume(False)
    assert eigenvalue_error_ok(result, values, a)
    assert result.other_eigenvalues.size == n - k
