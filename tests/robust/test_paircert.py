"""Certified stability margins for two real parameters (flexsat.robust.paircert and its use in
robust_stability_margin): against analytic margins, against closed-loop eigenvalues on grids
of the parameters (an independent check of the claim "stable on the whole square"), and on a
drive-angle loop where the D-G certificates alone gave [1.19, 10.47]."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from flexsat.robust import robust_stability_margin
from flexsat.robust.lft import closed_loop_matrix
from flexsat.robust.margin import _Loop
from flexsat.robust.paircert import certify_pair_margin

DRIVE_ANGLE = Path(__file__).parents[1] / "data" / "margin" / "drive_angle_rs.npz"


def _chain(w_c: float, w_k: float) -> control.StateSpace:
    """Two unit masses in a chain (springs k1 = 1 to the ground, k2 = 1 between them), both
    dampers c = 0.2 (1 + w_c delta_1) (delta_1 repeated twice), k2 (1 + w_k delta_2). With
    positive dampers and springs every mode is damped; all damping is lost at delta_1 =
    -1 / w_c (poles on j omega) and m2 comes loose at delta_2 = -1 / w_k (a pole at 0): the
    margin is min(1 / w_c, 1 / w_k) exactly."""
    c, k1, k2 = 0.2, 1.0, 1.0
    A = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [-(k1 + k2), k2, -2 * c, c],
            [k2, -k2, c, -c],
        ]
    )
    B = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-1.0, -1.0, -1.0], [0.0, 1.0, 1.0]])
    C = np.array(
        [
            [0.0, 0.0, w_c * c, 0.0],
            [0.0, 0.0, w_c * c, -w_c * c],
            [w_k * k2, -w_k * k2, 0.0, 0.0],
        ]
    )
    return control.ss(A, B, C, np.zeros((3, 3)))


def _parts(system: control.StateSpace, blocks):
    loop = _Loop(system, blocks)
    residues = np.einsum("ik,kj->kij", loop.Cf, loop.Bf)
    return loop, (loop.Af, residues, loop.Dp, tuple(b.size for b in loop.structure.blocks))


def _stable_on_square(system, sizes, half, points=41) -> bool:
    """Closed-loop eigenvalues on a grid of the square |x|, |y| <= half (its edges included):
    every one in the open left half-plane."""
    for x in np.linspace(-half, half, points):
        for y in np.linspace(-half, half, points):
            delta = np.diag([x] * sizes[0] + [y] * sizes[1])
            if np.max(np.linalg.eigvals(closed_loop_matrix(system, delta)).real) >= 0:
                return False
    return True


@pytest.mark.parametrize(("w_c", "w_k"), [(0.8, 0.5), (0.4, 0.9)])
def test_chain_margin_is_proved_just_below_and_not_above(w_c, w_k):
    system = _chain(w_c, w_k)
    margin = min(1 / w_c, 1 / w_k)
    _, args = _parts(system, [[-2, 0], [-1, 0]])
    omega = np.geomspace(0.05, 20.0, 30)
    below = certify_pair_margin(*args, margin * (1 - 1e-3), (0.0, np.inf), omega)
    assert below.proved
    # beyond the margin a zero lies in the square: nothing may prove it clear
    above = certify_pair_margin(*args, margin * (1 + 1e-2), (0.0, np.inf), omega, budget=120)
    assert not above.proved
    # the eigenvalues agree: stable on the square below, not on the one above
    assert _stable_on_square(system, (2, 1), margin * (1 - 1e-3), points=21)
    assert not _stable_on_square(system, (2, 1), margin * (1 + 1e-2), points=21)


def test_random_loops_certified_bounds_hold_against_eigenvalues():
    """Random stable loops with two real parameters (repeated 1 and 2 times): where the
    certificate proves a square, the closed loop is stable on a grid of it, and the margin's
    upper bound destabilises (a closed-loop pole on j omega)."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(12):
        n, sizes = 5, (1, 2)
        A = rng.normal(size=(n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
        B, C = rng.normal(size=(n, 3)), rng.normal(size=(3, n))
        system = control.ss(A, B, C, np.zeros((3, 3)))
        _, args = _parts(system, [[-1, 0], [-2, 0]])
        result = robust_stability_margin(system, [[-1, 0], [-2, 0]])
        lower, upper = result.margin_bounds
        assert lower <= upper
        if not np.isfinite(upper):
            continue
        assert result.pole_distance <= 1e-6 * max(1.0, abs(result.pole))
        proof = certify_pair_margin(*args, lower * (1 - 1e-9), (0.0, np.inf), result.omega)
        assert proof.proved
        assert _stable_on_square(system, sizes, lower * (1 - 1e-9), points=15)
        checked += 1
    assert checked >= 6


def test_drive_angle_margin_gap_within_a_tenth_of_a_percent():
    """A hub inertia (repeated 2) and a solar-array drive angle (repeated 8) of a 52-state
    loop: the D-G certificates prove only 1.193 where the loop loses well-posedness at
    delta_1 = -10.471 (the hub inertia vanishes: I - D Delta singular, an infinite critical
    frequency). The certificate over frequency intervals proves 10.4606 = (1 - 1e-3) 10.471."""
    data = np.load(DRIVE_ANGLE)
    system = control.ss(data["A"], data["B"], data["C"], data["D"])
    blocks = data["blocks"].tolist()
    result = robust_stability_margin(system, blocks, omega=data["omega"])
    lower, upper = result.margin_bounds
    assert upper == pytest.approx(10.471031467, rel=1e-8)
    assert np.isinf(result.critical_frequency)
    assert lower >= upper * (1 - 1.01e-3)
    assert result.mu_peak_bound == pytest.approx(1 / lower, rel=1e-12)
    # the grid's bounds are mu's (none above the certified peak)
    assert np.all(result.mu_upper <= result.mu_peak_bound * (1 + 1e-9))
    # independent: the closed loop is stable and well-posed on a grid of the proved square
    D = np.asarray(data["D"])[:10, :10]
    for x in np.linspace(-lower, lower, 9):
        for y in np.linspace(-lower, lower, 9):
            delta = np.diag([x] * 2 + [y] * 8)
            assert np.min(np.linalg.svd(np.eye(10) - D @ delta, compute_uv=False)) > 0
            assert np.max(np.linalg.eigvals(closed_loop_matrix(system, delta)).real) < 0
