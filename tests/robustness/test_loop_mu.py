"""mu on the loop that flies: the uncertain loop closed by the observer-based controller.

The small observer case of ``tests/conftest.py``: two real parameters (the panels' damping
+-99 %, the yaw inertia +-20 %), the continuous Kalman filter on the star tracker and gyros.
Checked independently of the LFT: each perturbed spacecraft is built from its parameters
(``perturb`` + ``build``) and closed by the same nominal controller
(``LoopController.closed_loop``). The uncertain loop closed by any perturbation is that
spacecraft's loop; every perturbation inside the certified margin (a sweep of the box and its
corners) leaves it stable; the reported worst perturbation scaled to the upper bound puts a pole
on the imaginary axis at the critical frequency.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flexsat import study
from flexsat.design import design
from flexsat.design.loop import study_controller
from flexsat.robust import closed_loop_matrix, robust_stability_margin
from flexsat.robustness.plant import parameter_lft, uncertain_loop
from flexsat.spacecraft import build, perturb


@pytest.fixture(scope="module")
def case(observer_config):
    loaded = study.load(observer_config)
    sc = loaded.spacecraft
    controller = study_controller(loaded, design(sc, loaded.design))
    options = loaded.robustness
    lft, _ = parameter_lft(loaded.config.params, options.parameters)
    loop = uncertain_loop(lft, sc.coordinate_kinds, controller, options)
    rs = loop.channels(outputs=("z_real", "z_unmodelled"), inputs=("w_real", "w_unmodelled"))
    margin = robust_stability_margin(rs, loop.real_blocks, omega=options.omega)
    return loaded, controller, loop, rs, margin


def _direct(loaded, controller, delta):
    """The loop's eigenvalues at normalised parameter values ``delta`` (block order), built
    from the parameters, not from the LFT."""
    values = {p.name: p.value(d) for p, d in zip(loaded.robustness.parameters, delta, strict=True)}
    a, b = build(perturb(loaded.config.params, values)).state_matrices()
    return np.linalg.eigvals(controller.closed_loop(a, b))


def _delta_matrix(loop, delta):
    sizes = [abs(block[0]) for block in loop.real_blocks]
    return np.diag(np.repeat(delta, sizes))


def test_the_uncertain_loop_is_the_perturbed_spacecraft_under_the_observer(case):
    loaded, controller, loop, rs, _ = case
    assert controller.feedback == "observer" and controller.dynamic
    # the controller's states join the loop's
    n = 2 * loaded.spacecraft.n_coordinates
    assert rs.nstates == n + controller.a.shape[0]
    for delta in ([0.0, 0.0], [0.7, -0.9], [-0.95, 0.6]):
        closed = np.linalg.eigvals(closed_loop_matrix(rs, _delta_matrix(loop, delta)))
        direct = _direct(loaded, controller, delta)
        gaps = np.abs(closed[:, None] - direct[None, :]).min(axis=1)
        assert np.max(gaps / np.maximum(1.0, np.abs(closed))) < 1e-8


def test_stable_inside_the_certified_margin_and_not_at_the_worst_perturbation(case):
    loaded, controller, _, _, margin = case
    lower, upper = margin.margin_bounds
    assert 0 < lower <= upper <= lower * (1 + 1e-2)
    # a grid of the box of half-width 0.999 lower and its corners: all asymptotically stable
    inside = 0.999 * lower
    grid = np.linspace(-inside, inside, 5)
    for delta in itertools.chain(itertools.product(grid, grid), [(inside, inside)]):
        eigenvalues = _direct(loaded, controller, delta)
        assert np.all(eigenvalues.real < 0), delta
    # the worst perturbation, of size upper: a closed-loop pole on j omega at the critical
    # frequency
    worst = np.asarray(margin.real_parameters)
    assert np.max(np.abs(worst)) == pytest.approx(upper, rel=1e-9)
    eigenvalues = _direct(loaded, controller, worst)
    nearest = eigenvalues[np.argmin(np.abs(eigenvalues - 1j * margin.critical_frequency))]
    assert abs(nearest.real) <= 1e-9 * abs(nearest)
    assert abs(nearest.imag) == pytest.approx(margin.critical_frequency, rel=1e-6)
