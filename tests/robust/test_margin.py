"""Robust stability margin: published robstab answers, analytic margins (Routh-Hurwitz), random
loops against closed-loop eigenvalue scans of the parameter box, and bad input."""

from __future__ import annotations

import doctest

import control
import numpy as np
import pytest

import flexsat.robust.margin
from flexsat.robust import MarginError, closed_loop_matrix, robust_stability_margin
from flexsat.robust.examples import (
    PID_MARGIN,
    TWO_MASS_SPRING_FREQUENCY,
    TWO_MASS_SPRING_MARGIN,
    damper,
    integral_control_margin,
    mass_spring_damper,
    pid_loop,
    two_mass_spring,
)


def _assert_verified(result, system):
    """The destabilising perturbation is in the structure, of size margin_bounds[1], and the
    loop closed by it has the reported pole on j omega_c to 1e-9."""
    lower, upper = result.margin_bounds
    assert result.destabilised
    assert lower <= upper
    assert np.linalg.norm(result.perturbation, 2) == pytest.approx(upper, rel=1e-9)
    wc = result.critical_frequency
    if np.isfinite(wc):
        assert result.pole_distance <= 1e-9 * max(1.0, wc)
        ev = np.linalg.eigvals(closed_loop_matrix(system, result.perturbation))
        assert np.min(np.abs(ev - 1j * wc)) <= 1e-9 * max(1.0, wc)
        assert abs(result.pole - 1j * wc) == pytest.approx(result.pole_distance, abs=1e-12)
    else:
        # a loss of well-posedness: I - D Delta singular
        assert result.pole_distance <= 1e-9


@pytest.fixture(scope="module")
def two_mass_spring_margin():
    system = two_mass_spring()
    return system, robust_stability_margin(system, [[-1, 0]] * 3)


def test_two_mass_spring_destabiliser_is_the_exact_margin(two_mass_spring_margin):
    # Published: [2.8826, 2.8864] at 575.0339 rad/s, wcu.k = 1.5773 (see uncertain_loops).
    # Exactly: on j omega the characteristic polynomial is real-proportional only where
    # atan(w) - atan(0.001 w) = pi / 3 (w = 575.0339), and there k(m1, m2) is explicit; the
    # vertex (m1, m2, k) = (1 - 0.2 t, 1 - 0.2 t, 1 + 0.2 t) meets it at t = 2.886359369.
    system, result = two_mass_spring_margin
    _assert_verified(result, system)
    lower, upper = result.margin_bounds
    assert upper == pytest.approx(2.886359369, rel=1e-8)
    assert TWO_MASS_SPRING_MARGIN[0] <= upper <= TWO_MASS_SPRING_MARGIN[1] * (1 + 1e-5)
    assert result.critical_frequency == pytest.approx(TWO_MASS_SPRING_FREQUENCY, rel=1e-6)
    assert np.allclose(result.real_parameters, [-upper, -upper, upper], rtol=1e-8)
    # wcu.k = 1 + 0.2 delta_k
    assert 1 + 0.2 * result.real_parameters[2] == pytest.approx(1.5773, abs=1e-4)
    assert lower <= upper


def test_two_mass_spring_margin_bounds_within_one_percent(two_mass_spring_margin):
    # robstab's published answer is [2.8826, 2.8864] (0.13 %); the margin's lower bound is
    # 1 / the peak of mu's upper bound, which on this purely real structure was ~2.2x
    # AB13MD's near 575 rad/s (issue 11 item 2) and is now as tight as AB13MD's
    _, result = two_mass_spring_margin
    assert result.gap <= 1e-2


def test_pid_loop_brackets_the_published_margin():
    # Published: [1.5960, 1.5993] at 4.8627 rad/s (see uncertain_loops); both are bounds on
    # the same margin, so the intervals must overlap, and ours is within 1 %.
    system = pid_loop()
    result = robust_stability_margin(system, [[-1, 0], [1, 1]])
    _assert_verified(result, system)
    lower, upper = result.margin_bounds
    assert lower <= PID_MARGIN[1] and upper >= PID_MARGIN[0]
    assert result.gap <= 1e-2
    assert 4.7 <= result.critical_frequency <= 5.0
    (complex_block,) = result.complex_blocks
    assert complex_block.shape == (1, 1)
    assert abs(complex_block[0, 0]) == pytest.approx(upper, rel=1e-9)


def test_discontinuous_mu_of_a_real_parameter_is_found_without_gridding_luck():
    # MATLAB "Getting Reliable Estimates of Robustness Margins": margin exactly 1 at 1 rad/s
    # (c = 0); mu is 0 at every other frequency, and the default grid does not contain 1.
    system = damper()
    result = robust_stability_margin(system, [[-1, 0]])
    _assert_verified(result, system)
    lower, upper = result.margin_bounds
    # The destabilising size is 1 to rounding (0.9999999999999998 has been seen).
    assert lower <= 1.0 <= upper + 1e-12 and result.gap <= 1e-2
    assert result.critical_frequency == pytest.approx(1.0, rel=1e-9)
    assert result.real_parameters[0] == pytest.approx(-1.0, rel=1e-9)


def test_integral_control_margin_is_the_routh_hurwitz_one():
    # Three real parameters, the margin where c k = m ki (see integral_control_margin).
    spreads = (0.2, 0.3, 0.25)
    system = mass_spring_damper(1.0, 2.0, 3.0, spreads, ki=1.0)
    exact, wc = integral_control_margin(1.0, 2.0, 3.0, 1.0, spreads)
    result = robust_stability_margin(system, [[-1, 0]] * 3)
    _assert_verified(result, system)
    lower, upper = result.margin_bounds
    assert lower <= exact <= upper * (1 + 1e-12)
    assert upper <= exact * 1.01 and lower >= exact * 0.99
    assert result.critical_frequency == pytest.approx(wc, rel=1e-6)
    assert np.allclose(result.real_parameters, [exact, -exact, -exact], rtol=1e-6)


@pytest.mark.parametrize(
    ("spreads", "frequency"),
    [
        # the stiffness reaches 0 first: a pole crosses at s = 0
        ((0.2, 0.3, 0.8), 0.0),
        # the mass reaches 0 first: a pole escapes through infinity (ill-posed loop)
        ((0.7, 0.3, 0.25), np.inf),
    ],
)
def test_second_order_margin_is_the_first_coefficient_to_vanish(spreads, frequency):
    # m s^2 + c s + k is stable iff m, c, k > 0 (Routh-Hurwitz): the margin is
    # 1 / max(spreads), where the coefficient with the largest relative spread reaches 0.
    system = mass_spring_damper(1.0, 0.4, 4.0, spreads)
    exact = 1 / max(spreads)
    result = robust_stability_margin(system, [[-1, 0]] * 3)
    _assert_verified(result, system)
    lower, upper = result.margin_bounds
    assert lower <= exact <= upper * (1 + 1e-9)
    assert result.gap <= 1e-2
    assert result.critical_frequency == frequency
    assert result.real_parameters[int(np.argmax(spreads))] == pytest.approx(-exact, rel=1e-9)


def _random_loop(rng: np.random.Generator, modes: int, channels: int) -> control.StateSpace:
    """Lightly damped modes in random coordinates, no feedthrough."""
    n = 2 * modes
    A = np.zeros((n, n))
    for i in range(modes):
        w, zeta = rng.uniform(0.5, 5.0), rng.uniform(0.05, 0.3)
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * zeta * w]]
    T = rng.normal(size=(n, n))
    A = T @ A @ np.linalg.inv(T)
    B, C = rng.normal(size=(n, channels)), 0.5 * rng.normal(size=(channels, n))
    return control.ss(A, B, C, np.zeros((channels, channels)))


def _abscissa(system: control.StateSpace, deltas: np.ndarray) -> np.ndarray:
    """Largest real part of the closed-loop poles for each perturbation, shape (len,)."""
    return np.array([np.max(np.linalg.eigvals(closed_loop_matrix(system, d)).real) for d in deltas])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_real_loops_against_eigenvalue_scans_of_the_box(seed):
    rng = np.random.default_rng(seed)
    m = 2 + seed % 2
    system = _random_loop(rng, 2, m)
    result = robust_stability_margin(system, [[-1, 0]] * m)
    _assert_verified(result, system)
    lower, _ = result.margin_bounds
    assert result.gap <= 1e-2
    # every closed loop of the box of size lower is stable (a grid of it, vertices included)
    axis = np.linspace(-1.0, 1.0, 9)
    grid = np.array(np.meshgrid(*[axis] * m)).reshape(m, -1).T * lower * (1 - 1e-9)
    assert np.all(_abscissa(system, [np.diag(p) for p in grid]) < 0)
    # and so is every closed loop along rays to the box's surface, scanned densely in size
    q = rng.uniform(-1.0, 1.0, size=(60, m))
    q[np.arange(60), rng.integers(0, m, 60)] = rng.choice([-1.0, 1.0], 60)
    sizes = np.linspace(0.0, 1.0, 41)[1:] * lower * (1 - 1e-9)
    scan = np.array([np.diag(s * qi) for qi in q for s in sizes])
    assert np.all(_abscissa(system, scan) < 0)


def test_random_mixed_loop_against_eigenvalue_scans_of_the_box():
    rng = np.random.default_rng(7)
    system = _random_loop(rng, 3, 3)
    result = robust_stability_margin(system, [[-1, 0], [-1, 0], [1, 1]])
    _assert_verified(result, system)
    lower, _ = result.margin_bounds
    assert result.gap <= 1e-2
    # real box x complex circle of size lower: every closed loop is stable
    axis = np.linspace(-1.0, 1.0, 9)
    reals = np.array(np.meshgrid(axis, axis)).reshape(2, -1).T
    phases = np.exp(2j * np.pi * np.arange(12) / 12)
    deltas = [
        np.diag(np.r_[r, p].astype(complex)) * lower * (1 - 1e-9) for r in reals for p in phases
    ]
    assert np.all(_abscissa(system, deltas) < 0)


def test_frequency_limits_restrict_the_search():
    system = damper()
    result = robust_stability_margin(system, [[-1, 0]], omega_limits=(2.0, 10.0))
    # between 2 and 10 rad/s no real damping change puts a pole on the axis; the certified
    # bound covers [2, 10] only, and far exceeds the margin at 1 rad/s
    assert result.omega_limits == (2.0, 10.0)
    assert result.margin_bounds[0] > 10
    assert np.all((result.omega >= 2.0) & (result.omega <= 10.0))


def test_no_uncertainty_coupling_gives_an_infinite_margin():
    system = control.ss([[-1.0]], [[0.0]], [[1.0]], [[0.0]])  # M(s) = 0
    result = robust_stability_margin(system, [[-1, 0]])
    assert result.margin_bounds == (np.inf, np.inf)
    assert not result.destabilised
    assert np.isnan(result.critical_frequency)


def test_bad_loops_are_refused():
    unstable = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(MarginError, match="not asymptotically stable"):
        robust_stability_margin(unstable, [[-1, 0]])
    with pytest.raises(MarginError, match="continuous-time"):
        robust_stability_margin(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.1), [[1, 1]])
    with pytest.raises(MarginError, match="need 2 outputs"):
        robust_stability_margin(damper(), [[-1, 0], [-1, 0]])
    with pytest.raises(ValueError, match="omega_limits"):
        robust_stability_margin(damper(), [[-1, 0]], omega_limits=(3.0, 1.0))
    with pytest.raises(ValueError, match="rtol"):
        robust_stability_margin(damper(), [[-1, 0]], rtol=0)


def test_plot_marks_the_critical_point():
    result = robust_stability_margin(damper(), [[-1, 0]])
    plot = result.plot()
    lines = list(plot.lines)
    assert len(lines) == 4
    x, y = lines[-1].get_data()
    assert x[0] == pytest.approx(1.0) and y[0] == pytest.approx(1 / result.margin_bounds[1])
    assert plot.axes[0, 0].get_xscale() == "log"


def test_docstring_example_runs():
    failures, _ = doctest.testmod(flexsat.robust.margin, raise_on_error=False)
    assert failures == 0


def test_neighbour_polish_of_the_certificates_is_right_and_tighter(monkeypatch):
    """Repeated real scalars with full Hermitian D, G. A solve that stops above the optimum
    leaves a loose certificate at its frequency, and the sweep also tries its neighbours'
    certificates there (``_Sweep._polish``). Where a solve stalls depends on rounding: with
    Dinkelbach's method off, this loop's solves stalled on one machine (margin lower bound
    0.02191 without the polish, 0.03488 with it) and not on another, one without AVX-512. So the
    stall is made here: mu's certificate at every fifth frequency of each call moved halfway to
    the identity (D) and G halved, a valid and looser certificate. With the polish the margin's
    lower bound is more than twice the one without (measured: 0.0243 against 0.0079; the
    default 0.03488), the upper bound is the same, and every margin is right: each upper bound
    verified by a closed-loop pole on j omega, and every closed loop of the box of the default
    margin's lower bound is stable (a grid of the two parameters, vertices included). The
    certificate over frequency intervals for two real parameters (robust.paircert), which
    would prove the margin without the D-G certificates, is off for the comparison."""
    import dataclasses

    from flexsat.robust import margin as margin_module

    rng = np.random.default_rng(12)
    system = _random_loop(rng, 3, 5)
    blocks = [[-3, 0], [-2, 0]]
    default = robust_stability_margin(system, blocks)
    _assert_verified(default, system)
    monkeypatch.setattr(margin_module, "_pair_certificate", lambda *args: None)
    solved = margin_module.mu

    def stalled(M, blocks, **options):
        bounds = solved(M, blocks, **options)
        N = M.shape[-1]
        loose = np.arange(M.shape[0]) % 5 == 1
        D, G = bounds.D.copy(), bounds.G.copy()
        size = np.real(np.einsum("sii->s", D[loose]))[:, None, None] / N
        D[loose] = 0.5 * (D[loose] + size * np.eye(N))
        G[loose] *= 0.5
        return dataclasses.replace(bounds, D=D, G=G)

    monkeypatch.setattr(margin_module, "mu", stalled)
    polished = robust_stability_margin(system, blocks)
    _assert_verified(polished, system)
    monkeypatch.setattr(margin_module._Sweep, "_polish", lambda self: None)
    plain = robust_stability_margin(system, blocks)
    _assert_verified(plain, system)
    lower = default.margin_bounds[0]
    assert polished.margin_bounds[0] >= 2 * plain.margin_bounds[0]
    assert polished.margin_bounds[0] <= lower * (1 + 1e-6)
    for result in (polished, plain):
        assert result.margin_bounds[1] == pytest.approx(default.margin_bounds[1], rel=1e-9)
    assert default.gap <= 1e-2
    axis = np.linspace(-1.0, 1.0, 11)
    grid = np.array(np.meshgrid(axis, axis)).reshape(2, -1).T * lower * (1 - 1e-9)
    deltas = [np.diag(np.r_[np.full(3, a), np.full(2, b)]) for a, b in grid]
    assert np.all(_abscissa(system, deltas) < 0)
