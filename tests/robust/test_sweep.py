"""Frequency sweeps: sharp flexible-mode peaks are found, and the worst perturbation is real."""

from __future__ import annotations

import control
import numpy as np
import pytest

from flexsat.robust import (
    ParameterTerm,
    RealParameter,
    critical_eigenvalue,
    frequency_response,
    mu,
    mu_response,
    second_order_lft,
    static_lower_lft,
)


def _flexible_loop(weight: float = 0.3):
    """Hub + one lightly damped panel mode, PD control, +-30 % panel stiffness (real) and
    input multiplicative uncertainty of size ``weight`` (complex)."""
    J, m, c, k, zeta = 10.0, 1.0, 2.0, 400.0, 0.002
    M0 = np.array([[J, c], [c, m]])
    K0 = np.diag([0.0, k])
    D0 = np.diag([0.0, 2 * zeta * np.sqrt(k * m)])
    F = np.array([[1.0], [0.0]])
    stiffness = RealParameter("k", (ParameterTerm(1, stiffness=np.diag([0.0, 0.3 * k])),))
    lft = second_order_lft(M0, D0, np.zeros((2, 2)), K0, F, [stiffness])
    A, B, C, D = (np.asarray(x) for x in (lft.plant.A, lft.plant.B, lft.plant.C, lft.plant.D))
    nr = lft.n_delta
    # tau = u + w_c, z_c = weight u: inputs [w_r, w_c, u], outputs [z_r, z_c, x]
    Bp = np.hstack([B[:, :nr], B[:, nr:], B[:, nr:]])
    Cp = np.vstack([C[:nr], np.zeros((1, 4)), C[nr:]])
    Dp = np.zeros((nr + 1 + 4, nr + 2))
    Dp[:nr, :nr] = D[:nr, :nr]
    Dp[:nr, nr:] = np.hstack([D[:nr, nr:], D[:nr, nr:]])
    Dp[nr, nr + 1] = weight
    plant = control.ss(A, Bp, Cp, Dp)
    gain = -np.array([[20.0, 0.0, 60.0, 0.0]])  # u = -(kp theta + kd theta')
    return static_lower_lft(plant, gain), [[-nr, 0], [1, 1]]


def test_frequency_response_matches_python_control():
    N, _ = _flexible_loop()
    omega = np.logspace(-1, 2, 30)
    ours = frequency_response(N, omega)
    theirs = np.moveaxis(N(1j * omega), -1, 0)
    assert np.allclose(ours, theirs, rtol=1e-10, atol=1e-12)


def test_sharp_peak_is_bracketed_and_the_worst_perturbation_destabilises():
    N, blocks = _flexible_loop()
    assert np.max(np.linalg.eigvals(N.A).real) < 0
    response = mu_response(N, blocks, np.logspace(-1, 2, 60))
    k = int(np.argmax(response.upper))
    assert 0 < k < response.omega.size - 1
    peak = response.upper[k]
    for j in (k - 1, k + 1):
        near_f = abs(response.omega[j] - response.omega[k]) <= 1e-3 * response.omega[k]
        near_v = abs(response.upper[j] - peak) <= 1e-3 * peak
        assert near_f or near_v
    # a dense grid around the peak finds nothing higher (beyond the bracketing tolerance)
    dense = np.linspace(response.omega[k - 1], response.omega[k + 1], 401)
    assert np.max(mu(frequency_response(N, dense), blocks).upper) <= peak * (1 + 2e-3)
    assert response.margin == pytest.approx(1 / response.peak_upper)
    assert response.peak_lower <= response.peak_upper
    wc = response.critical_frequency
    delta = response.worst_perturbation
    assert np.linalg.norm(delta, 2) == pytest.approx(1 / response.peak_lower, rel=1e-9)
    assert np.isreal(delta[0, 0])
    ev = critical_eigenvalue(N, delta, wc)
    assert abs(ev - 1j * wc) <= 1e-6 * wc


def test_grid_must_be_frequencies():
    N, blocks = _flexible_loop()
    with pytest.raises(ValueError, match="omega"):
        mu_response(N, blocks, [np.nan, 1.0])


def test_progress_is_reported_and_changes_nothing():
    system = control.ss(
        [[0.0, 1.0], [-4.0, -0.04]], [[0.0, 0.0], [1.0, 0.5]], [[1.0, 0.0], [0.3, 1.0]], 0.0
    )
    omega = np.logspace(-1, 1, 150)
    calls = []
    seen = mu_response(system, [[1, 1], [1, 1]], omega, progress=lambda d, t: calls.append((d, t)))
    quiet = mu_response(system, [[1, 1], [1, 1]], omega)
    assert np.array_equal(seen.upper, quiet.upper)
    # the grid (with points seeded at the lightly damped pole) in batches of 100
    assert calls[0][0] == 100 and calls[0][1] >= 150 and calls[1][0] == calls[0][1]
    assert all(d <= t for d, t in calls) and calls[-1][0] == calls[-1][1] == seen.omega.size


def _damped_stack(shape: tuple[int, int], omega: np.ndarray, seed: int) -> np.ndarray:
    """benchmarks/mu_classes.py's lightly damped system's response (10 modes, 0.5-50 rad/s)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import mu_classes

    return mu_classes.damped_stack(shape, omega, seed)


def _lmi_top(M: np.ndarray, D: np.ndarray, G: np.ndarray, bound: float) -> float:
    """Largest eigenvalue of M^H D M + j (G M - M^H G) - bound^2 D, relative to |D| (<= ~0
    where D, G prove mu <= bound), computed here without flexsat's certificate."""
    MH = M.conj().T
    F = MH @ D @ M + 1j * (G @ M - MH @ G) - bound**2 * D
    return float(np.linalg.eigvalsh((F + F.conj().T) / 2)[-1] / np.linalg.norm(D, 2))


def test_neighbour_polish_lowers_poor_bounds_and_each_one_is_certified():
    """A lightly damped system's response with four complex scalars (where D scaling alone
    is the bound): mu's bounds along the stack, then every third row's certificate replaced by
    a valid poor one (D = I, G = 0, the bound sigma_max). The polish brings those back to
    near mu's own bound from the neighbours' scalings, never goes above what it was
    given nor below mu's lower bound (a bound below mu would be wrong), and each bound it
    returns passes the LMI with the D, G it returns, checked with numpy's eigvalsh."""
    from flexsat.robust import block_structure
    from flexsat.robust.sweep import neighbour_polish

    omega = np.logspace(-1, 1.5, 120)
    M = _damped_stack((4, 4), omega, seed=3)
    blocks = [[1, 1]] * 4
    bounds = mu(M, blocks)
    s = block_structure(blocks, M.shape[-2:])
    padded = s.pad(M.astype(complex))
    poor = np.arange(1, 119, 3)
    upper, D, G = bounds.upper.copy(), bounds.D.copy(), bounds.G.copy()
    upper[poor] = np.linalg.norm(padded[poor], 2, axis=(1, 2))
    D[poor], G[poor] = np.eye(4), 0.0
    polished, Dp, Gp = neighbour_polish(padded, upper, D, G)
    assert np.all(polished <= upper)
    assert np.all(polished >= bounds.lower * (1 - 1e-9))
    # measured: median 1.017, largest 1.115 (near the sharp peaks, where the optimal
    # scalings move fastest from one frequency to the next)
    ratio = polished[poor] / bounds.upper[poor]
    assert np.median(ratio) <= 1.03 and np.max(ratio) <= 1.2
    assert np.mean(polished[poor] < 0.99 * upper[poor]) > 0.5  # it did something
    for k in range(omega.size):
        assert _lmi_top(padded[k], Dp[k], Gp[k], polished[k] * (1 + 1e-7)) <= 1e-9, k


def test_neighbour_polish_of_a_repeated_real_stack_is_certified_and_not_above_the_solve():
    """Repeated real scalars with full Hermitian D, G (where the solves can stop above the
    optimum): the polished bounds are never above mu's, never below its lower bound, and each
    passes the LMI with the returned D, G."""
    from flexsat.robust import block_structure
    from flexsat.robust.sweep import neighbour_polish

    blocks = [[-3, 0], [-2, 0]]
    M = _damped_stack((5, 5), np.logspace(-1, 1.5, 60), seed=4)
    bounds = mu(M, blocks, eigenvalues=False)  # the D-G solver (not realpair's exact path)
    padded = block_structure(blocks, M.shape[-2:]).pad(M.astype(complex))
    polished, Dp, Gp = neighbour_polish(padded, bounds.upper, bounds.D, bounds.G)
    assert np.all(polished <= bounds.upper)
    assert np.all(polished >= bounds.lower * (1 - 1e-9))
    for k in range(M.shape[0]):
        assert _lmi_top(padded[k], Dp[k], Gp[k], polished[k] * (1 + 1e-7)) <= 1e-9, k
