"""mu bounds: slycot's AB13MD, analytic cases, certificates, bad input and options (the published
cases are in test_published.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from flexsat.robust import BlockStructureError, mu

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "mu"


@pytest.fixture(scope="module")
def mu_classes():
    """The benchmarks' mu_classes: AB13MD as the reference (skipped without slycot)."""
    pytest.importorskip("slycot")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import mu_classes

    return mu_classes


def _random(rng, count, n):
    return rng.normal(size=(count, n, n)) + 1j * rng.normal(size=(count, n, n))


def _size(blocks):
    return sum(max(abs(r), c) for r, c in blocks)


def _hermitian_max_eig(X):
    return np.linalg.eigvalsh(0.5 * (X + np.conj(np.swapaxes(X, -1, -2))))[..., -1]


@pytest.mark.parametrize(
    "blocks",
    [
        [[3, 3], [-1, 0], [-1, 0]],
        [[1, 1], [-1, 0], [2, 2]],
        [[-1, 0], [-1, 0], [-1, 0], [2, 2]],
        [[2, 2], [2, 2], [-1, 0]],
    ],
)
def test_upper_bound_agrees_with_ab13md(blocks):
    slycot = pytest.importorskip("slycot")
    rng = np.random.default_rng(7)
    n = _size(blocks)
    matrices = _random(rng, 40, n)
    bounds = mu(matrices, blocks, tol=1e-6)
    nblock = np.array([abs(r) for r, _ in blocks])
    itype = np.array([1 if r < 0 else 2 for r, _ in blocks])
    # always cold: a warm start (x passed back) can hang with real blocks
    reference = np.array([slycot.ab13md(m, nblock, itype)[0] for m in matrices])
    rel = (bounds.upper - reference) / reference
    # Where flexsat's bound is lower than AB13MD's by more than 1e-4, its own lower bound must
    # show that AB13MD stopped short of the optimum (flexsat then sits on mu itself).
    agrees = np.abs(rel) <= 1e-4
    better = (rel < 0) & (bounds.lower >= bounds.upper * (1 - 1e-4))
    assert np.all(agrees | better), rel[~(agrees | better)]
    assert np.mean(agrees) > 0.9


def test_certificates_and_perturbations_hold():
    rng = np.random.default_rng(3)
    blocks = [[-2, 0], [2, 0], [1, 1], [-1, 0]]
    M = _random(rng, 30, 6)
    b = mu(M, blocks)
    assert np.all(b.lower <= b.upper)
    MH = np.conj(np.swapaxes(M, -1, -2))
    lmi = MH @ b.D @ M + 1j * (b.G @ M - MH @ b.G) - b.upper[:, None, None] ** 2 * b.D
    assert np.all(_hermitian_max_eig(lmi) <= 1e-9 * b.upper**2)
    assert np.all(np.linalg.eigvalsh(b.D)[:, 0] > 0)
    # G lives on the real blocks only, D is block diagonal
    assert np.allclose(b.G[:, 2:5, :], 0) and np.allclose(b.D[:, :2, 2:], 0)
    hit = b.lower > 0
    assert hit.mean() > 0.5
    delta = b.perturbation[hit]
    det = np.linalg.det(np.eye(6) - M[hit] @ delta)
    assert np.max(np.abs(det)) < 1e-8 * np.max(np.abs(np.linalg.det(M[hit])))
    assert np.allclose(np.linalg.norm(delta, 2, axis=(1, 2)) * b.lower[hit], 1.0)
    # the structure: real repeated scalars are real multiples of I, blocks are diagonal
    assert np.allclose(delta[:, 0, 0], delta[:, 1, 1]) and np.allclose(delta[:, 0, 0].imag, 0)
    assert np.allclose(delta[:, 2, 2], delta[:, 3, 3]) and np.allclose(delta[:, 0, 1:], 0)
    assert np.allclose(delta[:, 5, 5].imag, 0)


@pytest.mark.parametrize(
    "blocks", [[[3, 3], [2, 2]], [[2, 0], [3, 3]], [[1, 1], [1, 1], [1, 1]], [[4, 0]]]
)
def test_complex_structures_with_2s_plus_f_at_most_3_meet(blocks):
    rng = np.random.default_rng(11)
    b = mu(_random(rng, 30, _size(blocks)), blocks, tol=1e-6)
    assert np.max(b.gap) < 1e-5


def test_full_block_is_max_singular_value_and_repeated_scalar_is_spectral_radius():
    rng = np.random.default_rng(5)
    M = _random(rng, 10, 4)
    sigma = np.linalg.norm(M, 2, axis=(1, 2))
    rho = np.max(np.abs(np.linalg.eigvals(M)), axis=1)
    full = mu(M, [[4, 4]], tol=1e-6)
    assert np.allclose(full.upper, sigma, rtol=1e-9) and np.allclose(full.lower, sigma)
    scalar = mu(M, [[4, 0]], tol=1e-6)
    assert np.allclose(scalar.lower, rho, rtol=1e-6)
    assert np.allclose(scalar.upper, rho, rtol=1e-5)


def test_non_square_full_block_is_max_singular_value():
    rng = np.random.default_rng(6)
    M = rng.normal(size=(3, 2)) + 1j * rng.normal(size=(3, 2))  # Delta is 2 x 3
    b = mu(M, [[2, 3]])
    assert b.upper == pytest.approx(np.linalg.norm(M, 2), rel=1e-9)
    assert b.perturbation.shape == (2, 3)
    assert abs(np.linalg.det(np.eye(3) - M @ b.perturbation)) < 1e-10


def test_real_scalar_is_largest_real_eigenvalue():
    # eigenvalues 2 (real) and 1 +- 3j: a repeated real scalar only reaches the real one
    V = np.array([[1.0, 2.0, 0.0], [0.5, 1.0, 1.0], [0.0, 1.0, 3.0]])
    J = np.array([[2.0, 0, 0], [0, 1.0, 3.0], [0, -3.0, 1.0]])
    M = V @ J @ np.linalg.inv(V)
    b = mu(M, [[-3, 0]])
    assert b.lower == pytest.approx(2.0, rel=1e-9)
    assert b.upper >= 2.0 * (1 - 1e-9)
    assert np.isreal(b.perturbation).all()
    one = mu(np.array([[-3.0]]), [[-1, 0]])
    assert one.upper == pytest.approx(3.0, rel=1e-6) and one.lower == pytest.approx(3.0)
    # a complex scalar cannot be made singular by a real delta: mu = 0 (bound -> 0)
    assert mu(np.array([[1.0 + 1.0j]]), [[-1, 0]]).upper < 1e-3


def test_stacks_keep_their_shape_and_zero_matrices_give_zero():
    rng = np.random.default_rng(8)
    M = _random(rng, 6, 3).reshape(2, 3, 3, 3)
    M[1, 2] = 0
    b = mu(M, [[-1, 0], [2, 2]])
    assert b.upper.shape == (2, 3) and b.D.shape == (2, 3, 3, 3)
    assert b.perturbation.shape == (2, 3, 3, 3)
    assert b.upper[1, 2] == 0 and b.lower[1, 2] == 0


@pytest.mark.parametrize(
    ("blocks", "shape", "match"),
    [
        ([[2, 2], [1, 1]], (4, 4), "need M of shape"),
        ([[-2, 1]], (2, 2), "real full blocks are not supported"),
        ([[0, 0]], (0, 0), "sizes must be positive"),
        ([[1.5, 1]], (1, 1), "whole numbers"),
        ([1, 2, 3], (1, 1), "list of"),
    ],
)
def test_bad_structures_are_refused(blocks, shape, match):
    with pytest.raises(BlockStructureError, match=match):
        mu(np.ones(shape), blocks)


def test_nan_is_refused():
    M = np.eye(2)
    M[0, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        mu(M, [[1, 1], [1, 1]])


def _lightly_damped_response(omega):
    """5 x 5 response of three modes (damping 1 %): rows converge at very different speeds."""
    rng = np.random.default_rng(12)
    w = np.array([1.0, 3.0, 9.0])
    B = rng.normal(size=(3, 5))
    C = rng.normal(size=(5, 3))
    s = 1j * omega[:, None]
    modal = 1.0 / (s**2 + 2 * 0.01 * w * s + w**2)  # (F, 3)
    return np.einsum("im,fm,mj->fij", C, modal, B) + 0.1 * rng.normal(size=(5, 5))


def test_frequency_stack_mixed_bounds_are_certified_and_match_ab13md():
    slycot = pytest.importorskip("slycot")
    blocks = [[3, 3], [-1, 0], [-1, 0]]
    M = _lightly_damped_response(np.logspace(-0.5, 1.5, 60))
    b = mu(M, blocks)
    assert np.all(b.lower <= b.upper)
    MH = np.conj(np.swapaxes(M, -1, -2))
    lmi = MH @ b.D @ M + 1j * (b.G @ M - MH @ b.G) - b.upper[:, None, None] ** 2 * b.D
    assert np.all(_hermitian_max_eig(lmi) <= 1e-9 * b.upper**2)
    hit = b.lower > 0
    assert hit.mean() > 0.9
    delta = b.perturbation[hit]
    det = np.linalg.det(np.eye(5) - M[hit] @ delta)
    assert np.max(np.abs(det)) < 1e-8 * np.max(np.abs(np.linalg.det(M[hit])))
    assert np.allclose(delta[:, 3:, 3:].imag, 0) and np.allclose(delta[:, 3, 4], 0)
    reference = np.array([slycot.ab13md(m, np.array([3, 1, 1]), np.array([2, 1, 1]))[0] for m in M])
    assert np.all(b.upper <= reference * (1 + 1e-3))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"tol": -1}, "tol"),
        ({"tol": 0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"tol": 2}, "tol"),
        ({"tol": "1e-4"}, "tol"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"max_iterations": 2.5}, "max_iterations"),
        ({"scalings": "dense"}, "scalings"),
    ],
)
def test_bad_options_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        mu(np.eye(2), [[1, 1], [1, 1]], **options)


@pytest.mark.parametrize("scale", [1e-300, 1e-154, 1.0, 1e154, 1e300])
def test_bounds_scale_with_the_matrix_over_the_whole_double_range(scale):
    M = np.array([[1.0, 2.0], [3.0, 4.0]])
    reference = mu(M, [[1, 1], [1, 1]], tol=1e-8)
    b = mu(scale * M, [[1, 1], [1, 1]], tol=1e-8)
    assert np.isfinite(b.upper) and b.upper == pytest.approx(scale * reference.upper, rel=1e-9)
    assert b.lower == pytest.approx(scale * reference.lower, rel=1e-9)


def test_nilpotent_matrices_give_finite_bounds_without_exceptions():
    # issue 11: this raised LinAlgError (a singular solve in the real-eigenvalue closure)
    b = mu(np.triu(np.ones((7, 7)), 1), [[-3, 0], [1, 1], [3, 3]])
    assert np.isfinite(b.upper) and 0 <= b.lower <= b.upper
    rng = np.random.default_rng(9)
    for _ in range(20):
        T = rng.normal(size=(7, 7))
        M = T @ np.triu(rng.normal(size=(7, 7)), 1) @ np.linalg.inv(T)
        b = mu(M, [[-3, 0], [1, 1], [3, 3]])
        assert np.isfinite(b.upper) and 0 <= b.lower <= b.upper


def test_issue_mixed_example_is_at_its_limit_below_ab13md():
    # issue 11: flexsat gave 0.030094 (unchanged with tol = 1e-8), AB13MD 0.020157. mu = 0.02
    # (|M22| with M22 real: delta_2 = -50 alone closes the loop), and the D-G bound tends to it
    # as d2 / d1 -> infinity with G: AB13MD stops 0.8 % above.
    M = np.array([[0.03 + 0.05j, -0.02 - 0.02j], [0.02 - 0.01j, -0.02]])
    b = mu(M, [[-1, 0], [-1, 0]])
    assert b.lower == pytest.approx(0.02, rel=1e-9)
    assert 0.02 <= b.upper <= 0.02 * (1 + 1e-4)


def test_method_of_centres_on_repeated_complex_scalars():
    # regression: the centres' dual bound on a repeated complex block (no G scalings) broadcast
    # a per-matrix mask against per-eigenvalue values and raised ValueError
    from flexsat.robust import block_structure
    from flexsat.robust.centres import minimise_by_centres
    from flexsat.robust.scalings import Scalings

    basis = Scalings(block_structure([[2, 0], [1, 1]]))
    M = _random(np.random.default_rng(5), 4, 3)
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    found, D, G = minimise_by_centres(M, basis, np.zeros((4, 0)), np.zeros(4), 1e-6, 30)
    assert np.all(np.isfinite(found)) and np.all(found > 0)
    MH = np.conj(np.swapaxes(M, -1, -2))
    lmi = MH @ D @ M - (found * (1 + 1e-9))[:, None, None] * D
    assert np.all(_hermitian_max_eig(lmi) <= 1e-12)
    assert np.allclose(G, 0)


def test_real_part_closing_the_loop_exactly_is_not_a_crash():
    # tests/fuzz/test_mu_fuzz.py --fuzz-long, call 817: a real 3 x 3 M, a repeated real scalar
    # and a complex scalar. At one start of the lower bound I - M_rr Delta_r is singular to
    # LAPACK's LU but not to its SVD, and mu raised "LinAlgError: Singular matrix".
    M = np.array([
        [53.0230806411125, 90.26174925415363, 14.679523270258743],
        [100.1155026467452, 1.8127972551276401, -48.89319925807779],
        [29.78224276887784, 76.80311763735693, -34.25254964042057],
    ])  # fmt: skip
    bounds = mu(M, [[-2, 0], [1, 1]])
    # Certified independently of mu's code: Delta in the structure, of norm 1 / lower, makes
    # I - M Delta singular; the upper bound is no lower than it and (here) tight.
    delta = bounds.perturbation
    assert delta[0, 0] == delta[1, 1] and delta[0, 0].imag == 0
    assert np.count_nonzero(delta - np.diag(np.diag(delta))) == 0
    assert np.linalg.norm(delta, 2) == pytest.approx(1 / bounds.lower, rel=1e-9)
    assert np.linalg.svd(np.eye(3) - M @ delta, compute_uv=False)[-1] <= 1e-12 * np.abs(M).max()
    assert bounds.lower <= bounds.upper <= bounds.lower * (1 + 1e-6)


def test_full_hermitian_scalings_are_never_looser_than_diagonal_ones():
    """Full Hermitian D, G on repeated real scalars contain the diagonal ones, so their bound
    can only be smaller (to the solvers' tolerance, 1e-4 by default). A user's loop with a
    solar-array drive angle (a repeated real scalar of 8 beside one of 2, M(j 26.4687 rad/s) of
    its robust-stability channels, stored): the full layout stalls at 1.290, the centres among
    diagonal scalings reach 0.9928, the diagonal solve's cluster stage (Dinkelbach's levels)
    0.8875; the full solve now runs that stage too where its full layout stalled. Both
    certified: each bound passes the LMI with its own D, G (numpy's eigvalsh)."""
    M = np.load(DATA / "drive_angle_rs_26.4687.npy")
    blocks = [[-2, 0], [-8, 0]]
    # (the D-G solver: with eigenvalues=True this structure takes the exact path, realpair)
    full = mu(M, blocks, eigenvalues=False)
    diagonal = mu(M, blocks, scalings="diagonal", eigenvalues=False)
    assert float(full.upper) <= float(diagonal.upper) * (1 + 1e-4)
    assert float(diagonal.upper) <= 0.99276 * (1 - 0.1)
    for bounds in (full, diagonal):
        beta = float(bounds.upper) * (1 + 1e-7)
        F = M.conj().T @ bounds.D @ M + 1j * (bounds.G @ M - M.conj().T @ bounds.G)
        top = _hermitian_max_eig(F - beta**2 * bounds.D)
        assert top <= 1e-9 * np.linalg.norm(bounds.D, 2)


def test_the_full_solve_never_ends_above_the_diagonal_one_on_a_scaled_repeated_scalar(
    mu_classes,
):
    """A repeated real scalar of 3 beside a repeated complex one of 3, M with entries from
    1e-7 to 6e3 (issue 11: benchmarks/mu_classes.py, repeated class, seed 12, case 366, stored):
    every stage of the full Hermitian solve stalled near 18.7, while the diagonal solve reaches
    AB13MD's bound, 0.987 (the split structure's: its scalings are among the diagonal ones).
    The full scalings contain the diagonal ones, so the full bound must not end above the
    diagonal one (to tol), nor above AB13MD's by more than the issue's 0.1 %; both certified
    by their own D, G."""
    M = np.load(DATA / "repeated_scaled_seed12_case366.npy")
    blocks = [[-3, 0], [3, 0]]
    reference, certified = mu_classes.ab13md_bound(M, blocks)
    assert certified
    full = mu(M, blocks)
    diagonal = mu(M, blocks, scalings="diagonal")
    assert float(full.upper) <= float(diagonal.upper) * (1 + 1e-4)
    assert float(full.upper) <= reference * (1 + 1e-3)
    for bounds in (full, diagonal):
        assert 0 <= float(bounds.lower) <= float(bounds.upper)
        beta = float(bounds.upper) * (1 + 1e-7)
        F = M.conj().T @ bounds.D @ M + 1j * (bounds.G @ M - M.conj().T @ bounds.G)
        assert _hermitian_max_eig(F - beta**2 * bounds.D) <= 1e-9 * np.linalg.norm(F, 2)
        assert np.linalg.eigvalsh(bounds.D)[0] > 0


def test_a_large_nilpotent_case_whose_cluster_stage_stalled_is_as_tight_as_ab13md(mu_classes):
    """Issue 11's large class, mu_classes seed 64 case 292 (found on a machine without AVX-512;
    seeds 61-63 had passed): a nilpotent 19 x 12 M, three real scalars repeated 3 times, a 2 x 9
    and a 2 x 2 complex block and a real scalar repeated twice. The diagonal solve (the final
    layout of ``scalings="diagonal"``, and the full solve's safety net) stopped at 19.10, 59 %
    above AB13MD's certified 12.006 and 37 % above its own lower bound 12.005: the cluster stage
    from Newton's point stalled at 0.0813 ||M||, the centres at 0.0569, the optimum 0.0358. The
    cluster stage again from the centres' point reaches it. Both bounds certified by their own
    D, G."""
    M = np.load(DATA / "large_nilpotent_seed64_case292.npy")
    blocks = [[-3, 0], [-3, 0], [2, 9], [2, 2], [-2, 0]]
    reference, certified = mu_classes.ab13md_bound(M, blocks)
    assert certified and reference == pytest.approx(12.005868, rel=1e-6)
    for scalings in ("full", "diagonal"):
        bounds = mu(M, blocks, scalings=scalings)
        assert float(bounds.upper) <= reference * (1 + 1e-3), scalings
        assert 0 <= float(bounds.lower) <= float(bounds.upper)
        assert float(bounds.upper) - float(bounds.lower) <= 1e-4 * float(bounds.upper)


def test_tol_is_the_accuracy_of_both_bounds(mu_classes):
    """``tol`` governs the lower bound too (issue 11): no stage refines a matrix past it, and a
    smaller tol refines both bounds. On every 10th matrix of the mixed class stack, the
    matrices where the D-G bound is mu (the gap closes below 1e-8 at tol = 1e-8): at the
    default tol 1e-4 each gap is within it (not driven to 1e-9 as before), at 1e-8 the median
    gap is far smaller, and each run's bounds bracket the other's (both are certified: an
    upper bound by its D, G; a lower one by its perturbation)."""
    blocks, stack = mu_classes.class_stack("mixed")
    M = stack[::10]
    fine = mu(M, blocks, tol=1e-8)
    coarse = mu(M, blocks)
    met = fine.gap <= 1e-8
    assert met.sum() >= 50
    assert np.all(coarse.gap[met] <= 1e-4)
    assert np.median(fine.gap[met]) <= 1e-3 * np.median(coarse.gap[met])
    assert np.all(coarse.lower <= fine.upper * (1 + 1e-12))
    assert np.all(fine.lower <= coarse.upper * (1 + 1e-12))
    # the upper bounds of the rows where mu is the D-G bound agree to the coarse tol
    assert np.all(np.abs(coarse.upper[met] - fine.upper[met]) <= 1e-4 * fine.upper[met])


def test_lazy_sigma_max_claims_are_the_eager_ones():
    """The sigma_max(M) candidates' claims are formed lazily (``_GramClaim``): their floor
    (a Rayleigh quotient of M^H M less an allowance) must never exceed sigma_max(M)^2 as
    LAPACK computes it, whatever the matrix (generic, rank one, repeated singular values,
    condition 1e8, entries from 1e-6 to 1e6), the claims formed must be sigma_max(M)^2
    (against numpy's SVD), and ``_best_certified`` must return the same bound, D and G with
    lazy claims as with every claim formed beforehand (its order of checking does not
    matter)."""
    import importlib

    _mu = importlib.import_module("flexsat.robust.mu")
    rng = np.random.default_rng(11)
    S, N = 60, 4

    def cplx(*shape):
        return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)

    M = cplx(S, N, N)
    M[10:20] = cplx(10, N, 1) @ cplx(10, 1, N)  # rank one
    Q, _ = np.linalg.qr(cplx(10, N, N))
    M[20:30] = Q + 1e-9 * cplx(10, N, N)  # nearly unitary: sigma_max repeated
    U, _ = np.linalg.qr(cplx(10, N, N))
    V, _ = np.linalg.qr(cplx(10, N, N))
    M[30:40] = U * np.geomspace(1, 1e-8, N)[None, None, :] @ V  # condition 1e8
    M[40:] *= 10.0 ** rng.uniform(-6, 6, (20, 1, 1))
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    claim = _mu._GramClaim(M)
    floor = claim.floor()
    eager = _mu._largest_gram(M)
    assert np.all(floor <= eager)
    assert np.all(claim[np.arange(S)] == eager)
    assert np.allclose(eager, np.linalg.norm(M, 2, axis=(1, 2)) ** 2, rtol=1e-12, atol=0)
    # three candidates: D = I, a diagonal D with its own sigma_max claim, and one with a claim
    # of its own (a scaled identity's bound, larger than sigma_max(M)^2 on half the rows)
    d = 10.0 ** rng.uniform(-1, 1, (S, N))
    D = np.zeros((S, N, N), complex)
    D[:, np.arange(N), np.arange(N)] = d
    s = np.sqrt(d)
    balanced = s[:, :, None] * M / s[:, None, :]
    zero = np.zeros_like(M)
    identity = np.broadcast_to(np.eye(N, dtype=complex), M.shape).copy()
    other = eager * np.where(np.arange(S) % 2 == 0, 0.99, 1.5)
    lazy = [
        (identity, zero, _mu._GramClaim(M)),
        (D, zero, _mu._GramClaim(balanced)),
        (identity, zero, other),
    ]
    formed = [(identity, zero, eager), (D, zero, _mu._largest_gram(balanced)), lazy[2]]
    for a, b in zip(_mu._best_certified(M, lazy), _mu._best_certified(M, formed), strict=True):
        assert np.array_equal(a, b)


@pytest.fixture(scope="module")
def eosat_rp_rows(mu_classes):
    """40 frequencies of the eosat study's LQR robust-performance stack (stored), their
    structure, mu of the stack (lower <= upper checked), and the benchmarks' mu_classes (AB13MD
    as the reference)."""
    M = np.load(DATA / "eosat_lqr_rp_rows40_80.npz")["M"]
    blocks = [[-3, 0], [-3, 0], [-3, 0], [3, 3], [3, 9]]
    b = mu(M, blocks)
    assert np.all(b.lower <= b.upper)
    return M, blocks, b, mu_classes


def test_a_row_of_a_stack_is_bounded_as_tightly_as_alone_where_the_warm_start_misleads(
    eosat_rp_rows,
):
    """40 frequencies of the eosat study's LQR robust-performance stack (`flexsat run
    examples/eosat.toml`: N = 21, three real scalars repeated 3 times, a complex 3 x 3 and a
    3 x 9 full block), around its peak (row 19). Inside the stack the diagonal layout's warm
    start (scalings solved on every 8th row, interpolated) was worse there than Osborne's
    balancing, and Newton's method stalled from it: 0.171450, 0.115 % above AB13MD's bound on
    the same matrix (0.1712535), while the row alone, from the balancing, gives 0.171252. The
    peak is what the study reports: every row within 10 % of the stack's peak must be within
    0.1 % of AB13MD (issue 11), and the peak row within tol of its bound alone."""
    M, blocks, b, mu_classes = eosat_rp_rows
    peak = int(np.argmax(b.upper))
    assert peak == 19
    for row in np.flatnonzero(b.upper >= 0.9 * b.upper[peak]):
        reference, certified = mu_classes.ab13md_bound(M[row], blocks)
        assert certified
        assert b.upper[row] <= reference * (1 + 1e-3), (row, b.upper[row], reference)
    alone = mu(M[peak], blocks)
    assert abs(b.upper[peak] - alone.upper) <= 1e-4 * alone.upper


def test_rows_of_a_large_structure_far_below_its_peak_are_within_0_1_percent_of_ab13md(
    eosat_rp_rows,
):
    """The same 40 frequencies of the eosat study's LQR robust-performance stack (N = 21, an
    18-state satellite's LFT: three real scalars repeated 3 times, a complex 3 x 3 and a 3 x 9
    full block), every row this time, not only those near the peak: issue 11 asks for the upper
    bound within 0.1 % of AB13MD's on every structure AB13MD accepts (it solves the same D-G
    problem on the split structure, whose scalings are among the repeated blocks' diagonal
    ones). Rows 22, 27 and 28 of the stack were 9.7 %, 5.2 % and 0.7 % above it, rows 21 and 24
    alone 1.2 % and 7.7 %: the full Hermitian layout's stages (too large for Dinkelbach's
    method, K = 56) stopped above what the diagonal scalings prove, and the diagonal solve
    itself (K = 20) stalled up to 4.1 % above AB13MD without Dinkelbach's method. AB13MD's
    bound is checked against its own certificate, on the rows that failed (each AB13MD call
    at this size costs about as much as a row of the stack's mu)."""
    M, blocks, b, mu_classes = eosat_rp_rows
    for row in (21, 22, 24, 27, 28):
        reference, certified = mu_classes.ab13md_bound(M[row], blocks)
        assert certified
        assert b.upper[row] <= reference * (1 + 1e-3), (row, b.upper[row], reference)
        if row in (21, 24):
            alone = mu(M[row], blocks)
            assert alone.lower <= alone.upper <= reference * (1 + 1e-3), (row, alone.upper)


def test_the_drive_angle_studys_robust_performance_rows_are_within_0_1_percent_of_ab13md(
    mu_classes,
):
    """Six frequencies of the robust-performance stack of benchmarks/configs/drive_angle.toml
    (recorded from `flexsat robust`; structure [[-2, 0], [-8, 0], [3, 13]]: a hub inertia
    repeated twice, a solar-array drive angle repeated 8 times, a 3 x 13 performance block, N =
    23). Its diagonal layout (K = 21, K^2 N^2 = 2.3e5) was above the size at which Dinkelbach's
    method ran, and the other stages stalled: as this stack, rows 0, 2 and 3 were 3.6 %, 5.6 %
    and 15.3 % above AB13MD's bound (in the study's 40-row sample, up to 28 %; the study's own
    peak was right, the neighbours' scalings lowered those rows). The upper bound must be
    within 0.1 % of AB13MD's (issue 11), checked against AB13MD's own certificate."""
    M = np.load(DATA / "drive_angle_rp_rows.npz")["M"]
    blocks = [[-2, 0], [-8, 0], [3, 13]]
    b = mu(M, blocks)
    assert np.all(b.lower <= b.upper)
    for row in range(len(M)):
        reference, certified = mu_classes.ab13md_bound(M[row], blocks)
        assert certified
        assert b.upper[row] <= reference * (1 + 1e-3), (row, b.upper[row], reference)
