"""mu of two or three real scalars (flexsat.robust.realmu): exact values against independent
references.

- a brute-force minimisation over a fine delta grid (``mu_classes.real_scalar_reference``:
  exact zeros of det(I - M diag(delta)) found on a grid, one coordinate solved for), which is
  never above mu and below it by the grid's resolution;
- slycot's AB13MD D-G upper bound, which mu never exceeds;
- closed forms: a rank-one M (f affine in delta: a linear program, solved by duality), a
  diagonal M (mu = max |M_ii| over the real diagonal entries), a nilpotent M (mu = 0).

Random and degenerate cases: complex Gaussian, real, purely imaginary, rank one, nilpotent
(T N T^-1), rows and columns scaled by 1e-3..1e3, entries of 1e-6 and of 1e6.
"""

from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from flexsat.robust import mu
from flexsat.robust.realmu import _no_zero_in_cube as no_zero_in_cube
from flexsat.robust.realmu import coefficients, magnitudes, real_scalar_mu, two_scalars_exact

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import mu_classes

NILPOTENT = Path(__file__).parents[1] / "data" / "mu" / "two_real_scalars_nilpotent.npz"
TOL = 1e-4  # mu's default: the exact path's upper bound is at most lower / (1 - TOL / 10)


def _cases(k: int, rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    out = []
    for _ in range(3):
        out.append(("gaussian", rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k))))
    out.append(("real", rng.normal(size=(k, k)) + 0j))
    out.append(("imaginary", 1j * rng.normal(size=(k, k))))
    a, b = (rng.normal(size=k) + 1j * rng.normal(size=k) for _ in range(2))
    out.append(("rank_one", np.outer(a, b)))
    T = rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k))
    N = np.triu(rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)), 1)
    out.append(("nilpotent", T @ N @ np.linalg.inv(T)))
    left, right = 10.0 ** rng.uniform(-3, 3, size=(2, k))
    out.append(
        ("scaled", left[:, None] * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k))) * right)
    )
    out.append(("small", 1e-6 * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)))))
    out.append(("large", 1e6 * (rng.normal(size=(k, k)) + 1j * rng.normal(size=(k, k)))))
    return out


def _rank_one_mu(M: np.ndarray) -> float:
    """f = 1 - sum w_i delta_i (w = diag M): min ||delta||_inf subject to sum delta_i Re w_i = 1,
    sum delta_i Im w_i = 0 is a linear program whose dual gives mu = min over t of
    sum_i |Re w_i + t Im w_i|, a convex piecewise-linear function: attained at a breakpoint."""
    w = np.diag(M)
    t = -w.real[w.imag != 0] / w.imag[w.imag != 0]
    values = [np.sum(np.abs(w.real + s * w.imag)) for s in t] + [np.inf]
    return float(min(values)) if t.size else float(np.sum(np.abs(w.real)))


def _check_perturbation(M: np.ndarray, b) -> None:
    if b.lower == 0:
        return
    delta = b.perturbation
    assert np.allclose(delta, np.diag(np.diag(delta)))
    assert np.all(np.diag(delta).imag == 0)
    assert np.max(np.abs(np.diag(delta))) * b.lower == pytest.approx(1.0, rel=1e-12)
    loop = M @ delta
    smallest = np.linalg.svd(np.eye(len(M)) - loop, compute_uv=False)[-1]
    assert smallest <= 1e-8 * (1 + np.linalg.norm(loop, 2))


@pytest.mark.parametrize("k", [2, 3])
def test_exact_real_scalars_against_brute_force_grid(k):
    rng = np.random.default_rng(20261224 + k)
    exact = 0
    for kind, M in _cases(k, rng):
        blocks = [[-1, 0]] * k
        b = mu(M, blocks)
        context = f"{kind}: upper {b.upper}, lower {b.lower}"
        assert 0 <= b.lower <= b.upper, context
        _check_perturbation(M, b)
        scale = np.linalg.norm(M)
        radius = 1.5 / b.lower if b.lower > 0 else 1e3 / scale
        real = bool(np.all(M.imag == 0))
        points = 601 if (real and k == 3) else 20_001
        reference = mu_classes.real_scalar_reference(M, radius, points)
        # the grid's zeros are exact: never above mu, so never above a valid upper bound
        assert b.upper >= reference * (1 - 1e-9), context
        if kind == "rank_one":
            assert b.upper == pytest.approx(_rank_one_mu(M), rel=2 * TOL), context
        if b.exact:
            exact += 1
            assert b.upper <= b.lower / (1 - TOL / 10) * (1 + 1e-12), context
            if kind == "gaussian":
                # a simple root: proved at the tight margin (upper = lower / (1 - 1e-9))
                assert b.upper <= b.lower * (1 + 2e-9), context
            # and tight: the grid's resolution is 3 / (points - 1) relative (the real 3 x 3 grid:
            # a few times that, the minimiser lies between grid lines in two coordinates)
            assert b.lower >= reference * (1 - (3e-2 if points < 2000 else 2e-3)), context
    # the exact path takes the generic cases (complex Gaussian, scaled, small, large)
    assert exact >= 6


@pytest.mark.parametrize("k", [2, 3])
def test_exact_real_scalars_never_above_ab13md(k):
    slycot = pytest.importorskip("slycot")
    rng = np.random.default_rng(7 + k)
    M = rng.normal(size=(12, k, k)) + 1j * rng.normal(size=(12, k, k))
    M[::3] *= 10.0 ** rng.uniform(-3, 3, size=(4, k, 1))  # row scalings
    b = mu(M, [[-1, 0]] * k)
    # (a candidate proved only at the looser margin is compared with the D-G bound, which
    # may be kept instead)
    assert np.sum(b.exact) >= 10
    for m, up in zip(M, b.upper, strict=True):
        reference = slycot.ab13md(m, np.ones(k, dtype=int), np.ones(k, dtype=int))[0]
        # mu <= every D-G bound; the exact path adds TOL / 10 at most
        assert up <= reference * (1 + TOL / 10 + 1e-9)


def test_closed_forms():
    # diagonal M: f = prod (1 - M_ii delta_i): mu = the largest |M_ii| with M_ii real
    b = mu(np.diag([0.5, -2.0, 1.0 + 3.0j]), [[-1, 0]] * 3)
    # (the zero set is two planes here: the candidates are double roots, found to ~sqrt(eps))
    assert bool(b.exact) and b.upper == pytest.approx(2.0, rel=2e-5)
    assert b.lower == pytest.approx(2.0, rel=1e-7)
    # no real zero at all: f = 1 - 1j delta_1 + delta_2 delta_3 ... (M = 1j I: 1 - 1j delta_i per
    # factor never vanishes): mu = 0, proved on every chart of R^3
    b = mu(1j * np.eye(3), [[-1, 0]] * 3)
    assert bool(b.exact) and b.upper == 0 and b.lower == 0
    # nilpotent: f = 1, mu = 0 (the charts' proof fails at infinity: the D-G solver's bound)
    b = mu(np.triu(np.ones((3, 3)), 1), [[-1, 0]] * 3)
    assert b.upper <= 1e-8 and b.lower == 0


def test_box_proof_refuses_a_cube_that_holds_a_zero():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(20, 3, 3)) + 1j * rng.normal(size=(20, 3, 3))
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    _upper, lower, _delta, settled, _tight = real_scalar_mu(M, (1e-10,))
    assert np.all(settled)
    M = M[lower > 0]
    lower = lower[lower > 0]
    assert len(M) >= 15
    coef, mag = coefficients(M), magnitudes(M)
    r = 1 / lower
    # the cube through the zero found, and slightly larger: no proof can exist
    assert not np.any(no_zero_in_cube(coef, mag, r * 1.001, 3))
    assert np.all(no_zero_in_cube(coef, mag, r * 0.999, 3))


def _rational_f(M: np.ndarray, x: float, y: float) -> tuple[Fraction, Fraction, Fraction]:
    """det(I - M diag(x, y)) at the point (x, y) in exact rational arithmetic (real part,
    imaginary part), and the sum of its terms' moduli squared's scale (for a relative test)."""
    (a, b), (c, d) = [[(Fraction(v.real), Fraction(v.imag)) for v in row] for row in M]
    X, Y = Fraction(x), Fraction(y)
    one_minus_ax = (1 - a[0] * X, -a[1] * X)
    one_minus_dy = (1 - d[0] * Y, -d[1] * Y)
    bx = (b[0] * Y, b[1] * Y)  # m12 y
    cx = (c[0] * X, c[1] * X)  # m21 x
    re = one_minus_ax[0] * one_minus_dy[0] - one_minus_ax[1] * one_minus_dy[1]
    im = one_minus_ax[0] * one_minus_dy[1] + one_minus_ax[1] * one_minus_dy[0]
    re -= bx[0] * cx[0] - bx[1] * cx[1]
    im -= bx[0] * cx[1] + bx[1] * cx[0]
    size = (abs(a[0]) + abs(a[1])) * abs(X) + (abs(d[0]) + abs(d[1])) * abs(Y) + 1
    return re, im, size


def test_two_real_scalars_in_rational_arithmetic_agree_with_the_float_proof():
    """two_scalars_exact against the floating-point path (candidates and box proof: an
    independent method) where that path settles mu, over every kind of _cases, and its zero is
    one in exact arithmetic: f at the rounded point within 1e-12 of its terms."""
    rng = np.random.default_rng(20261225)
    compared = 0
    for _ in range(8):
        for kind, M in _cases(2, rng):
            value, xy, handled = two_scalars_exact(M[None])
            up, low, _, settled, _ = real_scalar_mu(M[None] / np.linalg.norm(M), (1e-9, 1e-5))
            if kind == "real":
                assert not handled[0]  # a curve of zeros: left to the float path
                continue
            assert handled[0], kind
            if settled[0]:
                compared += 1
                size = np.linalg.norm(M)
                assert low[0] * size * (1 - 1e-12) <= value[0] <= up[0] * size * (1 + 1e-12), kind
            if value[0] > 0:
                re, im, size = _rational_f(M, *xy[0])
                assert max(abs(re), abs(im)) <= Fraction(1, 10**12) * size, kind
                assert max(abs(xy[0])) * value[0] == pytest.approx(1.0, rel=1e-15)
    assert compared >= 40


def test_two_real_scalars_are_exact_where_det_m_is_at_the_rounding_level():
    """Nilpotent 2 x 2 matrices of issue 11's class generator (benchmarks/mu_classes.py, class
    "real", seed 17 case 76 and seed 25 case 12) whose det M, ~1e-19, is at the rounding level
    of its entries' products: mu ~ 5e-8 ||M||_F. Before the rational path the floating-point
    proof failed and the D-G certificate ended at its double-precision floor (1.9e-7 and
    1.7e-7, 60x above mu). Reference values: mpmath 1.3 at 60 digits, eliminating y from
    Re f = Im f = 0 (3.072398608e-9, 2.60066802e-9). AB13MD's bound on the second,
    1.97e-10, is below mu: its certificate, checked in double precision only, is wrong."""
    cases = np.load(NILPOTENT)
    for key, want in (("seed17_case76", 3.072398608e-9), ("seed25_case12", 2.60066802e-9)):
        M = cases[key]
        b = mu(M, [[-1, 0], [-1, 0]])
        assert bool(b.exact), key
        assert b.lower <= b.upper <= b.lower * (1 + 1e-14), key
        assert b.upper == pytest.approx(want, rel=1e-9), key
        # the perturbation is a zero of f in exact arithmetic
        x, y = np.diag(b.perturbation).real
        re, im, size = _rational_f(M, x, y)
        assert max(abs(re), abs(im)) <= Fraction(1, 10**12) * size, key
        # scaled by a power of two (exact): mu scales exactly with it
        for k in (-600, 600):
            scaled = mu(M * 2.0**k, [[-1, 0], [-1, 0]])
            assert scaled.upper == pytest.approx(b.upper * 2.0**k, rel=1e-14), (key, k)
