"""mu of two real parameters of any repetition (flexsat.robust.realpair), against closed forms,
an independent search for the zeros of det(I - M Delta), and the D-G bound."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.optimize

from flexsat.robust import mu
from flexsat.robust.realmu import real_scalar_mu
from flexsat.robust.realpair import (
    _resultant_roots_batch,
    _value,
    pair_coefficients,
    real_pair_mu,
)

MARGINS = (1e-9, 1e-5)
SIZES = [(1, 2), (2, 1), (2, 2), (1, 3), (3, 2), (2, 5)]
DRIVE_ANGLE = Path(__file__).parents[1] / "data" / "mu" / "drive_angle_rs_26.4687.npy"


def _delta(x: float, y: float, sizes: tuple[int, int]) -> np.ndarray:
    return np.diag([x] * sizes[0] + [y] * sizes[1])


def _random(rng: np.random.Generator, count: int, N: int) -> np.ndarray:
    M = rng.normal(size=(count, N, N)) + 1j * rng.normal(size=(count, N, N))
    return M / np.linalg.norm(M, axis=(1, 2))[:, None, None]


@pytest.mark.parametrize("sizes", SIZES)
def test_horner_values_agree_with_numpy_polyval2d(sizes):
    """_value (Horner's rule, vectorised over a stack) against numpy's polyval2d, point by
    point, at points up to 1e3 (the polynomials' values span many decades there)."""
    rng = np.random.default_rng(7 + sum(sizes))
    a, b = sizes[0] + 1, sizes[1] + 1
    coef = rng.normal(size=(6, a, b)) + 1j * rng.normal(size=(6, a, b))
    x = rng.normal(scale=30.0, size=(6, 9))
    y = rng.normal(scale=30.0, size=(6, 9))
    got = _value(coef, x, y)
    for s in range(6):
        want = np.polynomial.polynomial.polyval2d(x[s], y[s], coef[s])
        scale = np.polynomial.polynomial.polyval2d(np.abs(x[s]), np.abs(y[s]), np.abs(coef[s]))
        assert np.all(np.abs(got[s] - want) <= 1e-13 * scale)


@pytest.mark.parametrize("sizes", SIZES)
def test_the_real_form_of_the_conjugate_resultant_keeps_its_roots(sizes):
    """The resultant of f and its conjugate-coefficient polynomial by the real matrix
    polynomial (rows of P -> real parts, rows of conj(P) -> imaginary parts of P's) has the
    complex Sylvester pencil's roots, and each f's real zeros among them, x exactly real."""
    rng = np.random.default_rng(11 + sum(sizes))
    N = sum(sizes)
    M = _random(rng, 5, N)
    coef, _ = pair_coefficients(M, sizes)
    owner_c, roots_c = _resultant_roots_batch(coef, np.conj(coef))
    owner_r, roots_r = _resultant_roots_batch(coef, np.conj(coef), conjugate=True)
    for s in range(5):
        c, r = np.sort_complex(roots_c[owner_c == s]), roots_r[owner_r == s]
        assert c.size == r.size > 0
        # each complex-pencil root has a real-form root beside it (relative to its size)
        gap = np.min(np.abs(c[:, None] - r[None, :]), axis=1)
        assert np.all(gap <= 1e-7 * (1 + np.abs(c)))
        # the real form's roots are real or in conjugate pairs, to rounding
        assert np.allclose(np.sort_complex(r), np.sort_complex(np.conj(r)), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("sizes", SIZES)
def test_coefficients_give_the_determinant(sizes):
    rng = np.random.default_rng(sum(sizes))
    N = sum(sizes)
    M = rng.normal(size=(4, N, N)) + 1j * rng.normal(size=(4, N, N))
    coef, mag = pair_coefficients(M, sizes)
    for x, y in rng.normal(scale=2.0, size=(5, 2)):
        direct = np.linalg.det(np.eye(N) - M @ _delta(x, y, sizes))
        poly = np.einsum(
            "sab,a,b->s", coef, x ** np.arange(sizes[0] + 1), y ** np.arange(sizes[1] + 1)
        )
        np.testing.assert_allclose(poly, direct, rtol=1e-10, atol=1e-12)
    assert np.all(mag >= np.abs(coef) * (1 - 1e-12))


def test_no_repetition_agrees_with_the_multilinear_method():
    """sizes (1, 1) is realmu's case: the two exact methods agree."""
    M = _random(np.random.default_rng(3), 60, 2)
    _, lower, _, settled, _ = real_pair_mu(M, (1, 1), MARGINS)
    _, lower2, _, settled2, _ = real_scalar_mu(M, MARGINS)
    both = settled & settled2
    assert both.sum() >= 55
    np.testing.assert_allclose(lower[both], lower2[both], rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("sizes", SIZES)
def test_rank_one_closed_form(sizes):
    """M = u v^T: det(I - M Delta) = 1 - a x - b y with a, b the two blocks' parts of v^T u,
    zero for real x, y only at the solution of [Re a, Re b; Im a, Im b] (x, y) = (1, 0)."""
    rng = np.random.default_rng(10 + sum(sizes))
    N, r1 = sum(sizes), sizes[0]
    for _ in range(5):
        u = rng.normal(size=N) + 1j * rng.normal(size=N)
        v = rng.normal(size=N) + 1j * rng.normal(size=N)
        M = np.outer(u, v)
        scale = np.linalg.norm(M)
        a, b = v[:r1] @ u[:r1], v[r1:] @ u[r1:]
        x, y = np.linalg.solve([[a.real, b.real], [a.imag, b.imag]], [1.0, 0.0])
        expected = 1.0 / max(abs(x), abs(y))
        if expected / scale < 1 / 30:
            # a zero beyond 30 ||M||_F: the rounding of the vanishing minors (eps times their
            # Hadamard bounds, times its norm^N) swamps f there, and the D-G solver takes it
            continue
        upper, lower, xy, settled, _ = real_pair_mu((M / scale)[None], sizes, MARGINS)
        assert settled[0]
        assert lower[0] * scale == pytest.approx(expected, rel=1e-8)
        # proved at the first margin, or at the looser one (an isolated zero on the square's
        # side needs boxes of ~1e-9 of it)
        assert expected * (1 - 1e-8) <= upper[0] * scale <= expected / (1 - MARGINS[1]) * (1 + 1e-9)
        np.testing.assert_allclose(xy[0] / scale, [x, y], rtol=1e-7)


@pytest.mark.parametrize("sizes", [(2, 2), (1, 3), (3, 2)])
def test_block_diagonal_closed_form(sizes):
    """M = diag(M1, M2) with real eigenvalues (complex eigenvectors): det(I - M Delta) =
    det(I - x M1) det(I - y M2), zero on the lines x = 1 / lambda(M1), y = 1 / lambda(M2), so
    mu is the largest |eigenvalue| of either block (a zero set of curves, not points)."""
    rng = np.random.default_rng(20 + sum(sizes))
    for _ in range(4):
        blocks, largest = [], 0.0
        for r in sizes:
            V = rng.normal(size=(r, r)) + 1j * rng.normal(size=(r, r))
            lam = rng.uniform(-2.0, 2.0, r)
            blocks.append(V @ np.diag(lam) @ np.linalg.inv(V))
            largest = max(largest, np.max(np.abs(lam)))
        N = sum(sizes)
        M = np.zeros((N, N), complex)
        M[: sizes[0], : sizes[0]], M[sizes[0] :, sizes[0] :] = blocks
        bounds = mu(M, [[-sizes[0], 0], [-sizes[1], 0]])
        assert bool(bounds.exact)
        assert float(bounds.lower) == pytest.approx(largest, rel=1e-7)
        assert largest * (1 - 1e-7) <= float(bounds.upper) <= largest * (1 + 1.1e-5)


def _zeros_by_search(M: np.ndarray, sizes: tuple[int, int], radius: float, starts: int, seed: int):
    """Real zeros of det(I - M Delta) found by least squares on (Re, Im) from random starts in
    the square of ``radius`` (independent of the resultants): the verified ones, (K, 2)."""
    rng = np.random.default_rng(seed)
    N = M.shape[0]

    def residual(p):
        f = np.linalg.det(np.eye(N) - M @ _delta(p[0], p[1], sizes))
        return [f.real, f.imag]

    found = []
    for start in rng.uniform(-radius, radius, size=(starts, 2)):
        sol = scipy.optimize.least_squares(residual, start, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        A = np.eye(N) - M @ _delta(*sol.x, sizes)
        sv = np.linalg.svd(A, compute_uv=False)
        if sv[-1] <= 1e-9 * np.linalg.norm(M, 2) * np.max(np.abs(sol.x)):
            found.append(sol.x)
    return np.array(found).reshape(-1, 2)


@pytest.mark.parametrize("real", [False, True])
@pytest.mark.parametrize("sizes", [(1, 2), (2, 2), (2, 3)])
def test_random_cases_against_a_search_and_the_dg_bound(sizes, real):
    """Complex M (isolated real zeros) and real M (as at zero frequency: curves of zeros)."""
    rng = np.random.default_rng(30 + sum(sizes) + 100 * real)
    N = sum(sizes)
    M = _random(rng, 12, N)
    if real:
        M = M.real / np.linalg.norm(M.real, axis=(1, 2))[:, None, None]
    upper, lower, xy, settled, _ = real_pair_mu(M, sizes, MARGINS)
    dg = mu(M, [[-sizes[0], 0], [-sizes[1], 0]], eigenvalues=False)
    assert np.all(upper <= dg.upper * (1 + 1e-9))
    assert np.sum(settled) >= 10
    for i in np.flatnonzero(lower > 0):
        # the lower bound's perturbation closes the loop, at norm 1 / lower
        A = np.eye(N) - M[i] @ _delta(*xy[i], sizes)
        assert np.linalg.svd(A, compute_uv=False)[-1] <= 1e-8 * np.max(np.abs(xy[i]))
        assert np.max(np.abs(xy[i])) == pytest.approx(1.0 / lower[i], rel=1e-12)
    for i in range(len(M)):
        # no zero found by the search lies inside the square the upper bound proves free
        radius = 3.0 / max(upper[i], 0.05)
        zeros = _zeros_by_search(M[i], sizes, radius, 40, seed=i)
        if zeros.size:
            assert np.min(np.max(np.abs(zeros), axis=1)) >= (1.0 / upper[i]) * (1 - 1e-6)
            if settled[i]:
                # and mu is attained: the search finds nothing smaller than the zero found
                assert np.min(np.max(np.abs(zeros), axis=1)) * lower[i] >= 1 - 1e-6


def test_mu_takes_the_exact_path_and_returns_a_perturbation():
    rng = np.random.default_rng(40)
    M = rng.normal(size=(6, 5, 5)) + 1j * rng.normal(size=(6, 5, 5))
    bounds = mu(M, [[-2, 0], [-3, 0]])
    assert np.all(bounds.exact[bounds.lower > 0])
    for Mi, lower, P in zip(M, bounds.lower, bounds.perturbation, strict=True):
        if lower > 0:
            assert np.linalg.norm(P, 2) == pytest.approx(1.0 / lower, rel=1e-9)
            sv = np.linalg.svd(np.eye(5) - Mi @ P, compute_uv=False)
            assert sv[-1] <= 1e-8 * np.linalg.norm(Mi, 2) * np.linalg.norm(P, 2)
    assert np.all(bounds.lower <= bounds.upper)
    dg = mu(M, [[-2, 0], [-3, 0]], eigenvalues=False)
    assert np.all(bounds.upper <= dg.upper * (1 + 1e-9))


def test_a_drive_angle_beside_a_hub_inertia():
    """The user's loop (benchmarks/configs/drive_angle.toml) at 26.47 rad/s: the D-G bound
    (full Hermitian scalings) is 0.89, but no real perturbation with both parameters below
    340 closes the loop (the square proved free of zeros, mu <= 2.9e-3; on a grid of it
    I - M Delta is nowhere singular: its smallest singular value relative to ||M||_2
    ||Delta|| stays above the 1e-8 at which a zero is verified, 7e-8 at the least)."""
    M = np.load(DRIVE_ANGLE)
    bounds = mu(M, [[-2, 0], [-8, 0]])
    dg = mu(M, [[-2, 0], [-8, 0]], eigenvalues=False)
    assert float(dg.upper) > 0.8
    upper = float(bounds.upper)
    assert upper < 0.05
    assert float(bounds.lower) <= upper
    side = np.linspace(-1.0, 1.0, 81) / upper
    X, Y = np.meshgrid(side, side, indexing="ij")
    d = np.concatenate([np.repeat(X[..., None], 2, -1), np.repeat(Y[..., None], 8, -1)], -1)
    sv = np.linalg.svd(np.eye(10) - M * d[..., None, :], compute_uv=False)
    # (the distance to singularity, relative as in the verification of a zero: 1e-8 there)
    size = np.linalg.norm(M, 2) * np.maximum(np.abs(X), np.abs(Y))
    assert np.min(sv[..., -1] / np.maximum(size, 1e-300)) > 1e-8


SCALED_PAIRS = Path(__file__).parents[1] / "data" / "mu" / "real_pairs_scaled.npz"


SCALED_CASES = [
    "seed13_case238",
    "seed14_case142",
    "seed18_case86",
    "seed22_case286",
    "seed24_case398",
]


@pytest.mark.parametrize("case", SCALED_CASES)
def test_badly_scaled_pairs_are_bounded_as_tightly_as_ab13md(case):
    """Two repeated real scalars, M scaled by rows and columns from 1e-3 to 1e3 (issue 11:
    benchmarks/mu_classes.py, repeated class, the seed and case named, stored). mu's exact path
    marked them exact with bounds 1.6 to 19 times AB13MD's: where no zero was found, the square
    proved free stopped at FAR ||M||_F (mu <= ||M||_F / 1024, far above these loops' gains:
    ||M||_F is set by entries the loops do not see), and where one was found, the square below
    it proved only by halves (a 2x gap, seed 18), with the D-G solve skipped on both. The
    bound must be within AB13MD's 0.1 % (its certificate checked), lower <= upper, and a
    lower bound's perturbation must make I - M Delta singular."""
    pytest.importorskip("slycot")
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import mu_classes

    stored = np.load(SCALED_PAIRS)
    M, blocks = stored[case], stored[case + "_blocks"].tolist()
    reference, certified = mu_classes.ab13md_bound(M, blocks)
    assert certified
    bounds = mu(M, blocks)
    upper, lower = float(bounds.upper), float(bounds.lower)
    assert 0 <= lower <= upper <= reference * (1 + 1e-3)
    if lower > 0:
        P = bounds.perturbation
        assert np.linalg.norm(P, 2) == pytest.approx(1.0 / lower, rel=1e-9)
        sv = np.linalg.svd(np.eye(M.shape[0]) - M @ P, compute_uv=False)
        assert sv[-1] <= 1e-8 * np.linalg.norm(M, 2) * np.linalg.norm(P, 2)


def test_a_stack_of_mixed_degrees_gives_each_matrix_its_own_result():
    """The candidates are found for the whole stack at once, grouped by the polynomials'
    degrees: matrices whose degrees differ (a second block that M maps to zero: f has degree 0
    in y exactly) sit beside generic ones and rank-one ones (rounding-level leading
    coefficients), and each must get what it gets alone, and its closed form where known."""
    rng = np.random.default_rng(77)
    sizes = (2, 3)
    N = sum(sizes)
    stack, expected = [], []
    # rank one: the zero solves [Re a, Re b; Im a, Im b] (x, y) = (1, 0)
    u = rng.normal(size=N) + 1j * rng.normal(size=N)
    v = rng.normal(size=N) + 1j * rng.normal(size=N)
    a, b = v[:2] @ u[:2], v[2:] @ u[2:]
    x, y = np.linalg.solve([[a.real, b.real], [a.imag, b.imag]], [1.0, 0.0])
    stack.append(np.outer(u, v))
    expected.append(1.0 / max(abs(x), abs(y)))
    # rows of the second block zero: f = det(I - x M1), mu = the largest real |eigenvalue|
    V = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))
    M1 = V @ np.diag([0.7, -1.3]) @ np.linalg.inv(V)
    M = np.zeros((N, N), complex)
    M[:2, :2] = M1
    M[:2, 2:] = rng.normal(size=(2, 3))
    stack.append(M)
    expected.append(1.3)
    # generic complex and real ones (no closed form)
    stack += [rng.normal(size=(N, N)) + 1j * rng.normal(size=(N, N)), rng.normal(size=(N, N))]
    expected += [None, None]
    stack = np.array(stack)
    scale = np.linalg.norm(stack, axis=(1, 2))
    unit = stack / scale[:, None, None]
    together = real_pair_mu(unit, sizes, MARGINS)
    for s in range(len(stack)):
        alone = real_pair_mu(unit[s : s + 1], sizes, MARGINS)
        for joint, single in zip(together, alone, strict=True):
            np.testing.assert_allclose(joint[s], single[0], rtol=1e-12, atol=0)
        if expected[s] is not None:
            assert together[3][s]
            assert together[1][s] * scale[s] == pytest.approx(expected[s], rel=1e-8)
