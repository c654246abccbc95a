"""mu lower bounds with real blocks: exact perturbations, true values found by brute force or in
closed form, the paper's Figure 7, and every bound below a certified upper bound."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat import robustness
from flexsat.robust import frequency_response, mu
from flexsat.robust.blocks import block_structure
from flexsat.robust.examples import TWO_MASS_SPRING_FREQUENCY, two_mass_spring
from flexsat.robust.lower import ascend, exact_lower_bound

# the frequency where the two-mass-spring loop's characteristic polynomial is real-proportional
# for every parameter value: atan(w) - atan(0.001 w) = pi / 3
OMEGA_STAR = 575.0338909854285


def _exact(M, delta, lower):
    """Every perturbation makes I - M Delta singular and has norm 1 / lower (where lower > 0)."""
    N = M.shape[-1]
    hit = lower > 0
    residual = np.linalg.svd(np.eye(N) - M[hit] @ delta[hit], compute_uv=False)[:, -1]
    size = np.linalg.norm(delta[hit], 2, axis=(1, 2))
    scale = 1 + np.linalg.norm(M[hit], 2, axis=(1, 2)) * size
    assert np.all(residual <= 1e-9 * scale)
    assert np.allclose(size * lower[hit], 1.0, rtol=1e-9)


def _certified_upper(M, D, G):
    """The bound the D-G scalings prove (generalised eigenvalue), recomputed here."""
    MH = np.conj(np.swapaxes(M, -1, -2))
    X = MH @ D @ M + 1j * (G @ M - MH @ G)
    X = 0.5 * (X + np.conj(np.swapaxes(X, -1, -2)))
    D = 0.5 * (D + np.conj(np.swapaxes(D, -1, -2)))
    L = np.linalg.cholesky(D)
    Li = np.linalg.inv(L)
    top = np.linalg.eigvalsh(Li @ X @ np.conj(np.swapaxes(Li, -1, -2)))[:, -1]
    return np.sqrt(np.maximum(top, 0.0))


def test_figure_7_robust_stability_lower_bound_meets_the_upper_bound():
    # examples/paper.toml, Figure 7: the RS structure is three real hub-inertia scalars and a
    # full complex block; between 35 and 100 rad/s the real parameters nearly close the loop
    # alone, which the power iteration missed (lower bound down to 0.02 under 0.15).
    study = robustness.analyse("examples/paper.toml")
    rs = study.robust_stability
    high = rs.upper > 0.5 * rs.peak_upper
    assert np.any(high & (rs.omega > 35) & (rs.omega < 100))
    assert np.all(rs.lower[high] >= 0.95 * rs.upper[high])
    assert np.all(rs.lower <= rs.upper)


def test_two_mass_spring_reaches_the_true_value_at_the_critical_frequency():
    # At OMEGA_STAR, det(I - M diag(d)) is affine in d3 with real d3 = -alpha / beta for every
    # (d1, d2); the smallest max|d| over a fine grid of (d1, d2) (brute force) is the true mu.
    M = frequency_response(two_mass_spring(), np.array([OMEGA_STAR]))[0]
    axis = np.linspace(-4.0, 4.0, 801)
    d1, d2 = (x.ravel() for x in np.meshgrid(axis, axis))

    def det(d3):
        d = np.stack([d1, d2, np.full_like(d1, d3)], axis=1)
        return np.linalg.det(np.eye(3) - M * d[:, None, :])

    alpha = det(0.0)
    beta = det(1.0) - alpha
    d3 = -alpha / beta
    assert np.max(np.abs(d3.imag) / (1 + np.abs(d3))) < 1e-6
    true_mu = 1 / np.min(np.maximum(np.maximum(np.abs(d1), np.abs(d2)), np.abs(d3.real)))
    assert true_mu == pytest.approx(1 / 2.886359369, rel=2e-3)  # the grid's resolution
    bounds = mu(M, [[-1, 0]] * 3)
    assert bounds.lower == pytest.approx(1 / 2.886359369, rel=1e-8)
    assert bounds.lower >= true_mu * (1 - 2e-3)
    # elsewhere mu = 0.2: only m1 = 0 (or m2 = 0) with k = 0 makes the loop singular. There the
    # zero set of det(I - M diag(d)) holds the line d1 = d3 = -5 for every d2 (mpmath at 60
    # digits, on these very matrices: roots at d1 = d3 = -5 to 1e-16 for d2 = -4.45 and -5), a
    # minimiser that is not isolated (and M, entries from 1e-6 to 8e3, is singular: cond 2e20),
    # so the computed candidate is accurate to a few sqrt(eps) (1.5e-8) relative, not to eps:
    # 1e-9 from 0.2 where this test was written, 6.7e-8 on a machine without AVX-512 (its BLAS
    # kernels round otherwise). The certified upper bound is never below the true value.
    near = mu(frequency_response(two_mass_spring(), np.array([500.0, 650.0])), [[-1, 0]] * 3)
    assert np.allclose(near.lower, 0.2, rtol=1e-6)
    assert np.allclose(near.upper, 0.2, rtol=1e-6)
    assert np.all(near.upper >= 0.2 * (1 - 1e-12))
    assert abs(OMEGA_STAR - TWO_MASS_SPRING_FREQUENCY) < 1e-4


def _real_mu_by_elimination(M: np.ndarray) -> float:
    """mu of three real scalars: det(I - M diag(d)) = alpha + beta d3 with alpha, beta bilinear
    in (d1, d2); for each d1 of a fine grid, Im(alpha conj(beta)) = 0 is a quadratic in d2, and
    d3 = -alpha / beta then is real. The smallest max |d| over the solutions is 1 / mu."""
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], float)
    values = np.linalg.det(np.eye(3) - M * corners[:, None, :])

    def monomials(d):
        d1, d2, d3 = d.T
        return np.stack([d1**0, d1, d2, d3, d1 * d2, d1 * d3, d2 * d3, d1 * d2 * d3], axis=1)

    c = np.linalg.solve(monomials(corners), values)
    d1 = np.linspace(-6.0, 6.0, 240001)
    a0, a1 = c[0] + c[1] * d1, c[2] + c[4] * d1  # alpha = a0 + a1 d2
    b0, b1 = c[3] + c[5] * d1, c[6] + c[7] * d1  # beta = b0 + b1 d2
    qa = np.imag(a1 * np.conj(b1))
    qb = np.imag(a0 * np.conj(b1) + a1 * np.conj(b0))
    qc = np.imag(a0 * np.conj(b0))
    disc = qb**2 - 4 * qa * qc
    best = np.inf
    for sign in (-1.0, 1.0):
        with np.errstate(invalid="ignore", divide="ignore"):
            d2 = (-qb + sign * np.sqrt(disc)) / (2 * qa)
            d3 = -(a0 + a1 * d2) / (b0 + b1 * d2)
        size = np.maximum(np.maximum(np.abs(d1), np.abs(d2)), np.abs(d3.real))
        ok = (disc >= 0) & np.isfinite(size)
        best = min(best, float(np.min(size[ok], initial=np.inf)))
    return 1 / best


def test_purely_real_lower_bound_reaches_mu_by_elimination():
    rng = np.random.default_rng(5)
    M = np.array([rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3)) for _ in range(12)])
    M[6:] = M[6:].real + 0.1j * M[6:].imag
    # the first has mu = 0; the last, alone, was missed (0.83 for 1.55) before the ascent also
    # started from the midpoints of the box's edges and faces
    for Mi in M[1:]:
        bounds = mu(Mi, [[-1, 0]] * 3)
        _exact(Mi[None], bounds.perturbation[None], bounds.lower[None])
        # the grid in d1 (step 5e-5) puts the elimination's value at most ~1e-3 below mu
        assert bounds.lower >= _real_mu_by_elimination(Mi) * (1 - 2e-3)


def _rank_one_mixed(rng):
    """M = u v^T + small, one real and one complex scalar: mu by a scan of the real value."""
    u = rng.normal(size=2) + 1j * rng.normal(size=2)
    v = rng.normal(size=2) + 1j * rng.normal(size=2)
    M = np.outer(u, v) + 0.05 * (rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2)))
    # nearly real closing of the real block alone: M[0, 0] close to the real axis
    M[0, 0] = abs(M[0, 0]) * np.exp(1j * rng.uniform(-0.01, 0.01))
    return M


def test_mixed_lower_bound_meets_the_true_value_near_real_closing():
    # det(I - M diag(dr, dc)) = 1 - a dr - d dc + (a d - b c) dr dc is affine in dc: for each
    # real dr the smallest complex dc is explicit, so mu = 1 / min over dr (a dense scan).
    rng = np.random.default_rng(4)
    M = np.array([_rank_one_mixed(rng) for _ in range(12)])
    bounds = mu(M, [[-1, 0], [1, 1]])
    _exact(M, block_structure([[-1, 0], [1, 1]]).pad(bounds.perturbation), bounds.lower)
    dr = np.linspace(-30, 30, 600001)
    for Mi, low, up in zip(M, bounds.lower, bounds.upper, strict=True):
        a, b, c, d = Mi.ravel()
        dc = (1 - a * dr) / (d - (a * d - b * c) * dr)
        true_mu = 1 / np.min(np.maximum(np.abs(dr), np.abs(dc)))
        assert low <= up
        assert low == pytest.approx(true_mu, rel=1e-3)


@pytest.mark.parametrize(
    "blocks",
    [
        [[-1, 0], [-1, 0], [-1, 0]],  # purely real
        [[-2, 0], [-2, 0]],  # repeated real, r = 2
        [[-1, 0], [-1, 0], [2, 2]],  # mixed, full block
        [[-3, 0], [1, 1], [2, 2]],  # repeated real r = 3 with complex blocks
        [[-1, 0], [2, 0]],  # real and a repeated complex scalar
    ],
)
def test_lower_bounds_are_exact_and_below_certified_upper_bounds(blocks):
    rng = np.random.default_rng(len(blocks) + blocks[0][0])
    n = sum(max(abs(r), c) for r, c in blocks)
    M = rng.normal(size=(40, n, n)) + 1j * rng.normal(size=(40, n, n))
    # half of them nearly real, where real blocks matter most
    M[20:] = M[20:].real + 0.05j * M[20:].imag
    bounds = mu(M, blocks)
    structure = block_structure(blocks)
    delta = structure.pad(bounds.perturbation)
    # the returned lower bound is clipped to the upper one: compare its perturbation instead
    raw = np.where(
        bounds.lower > 0, 1 / np.maximum(np.linalg.norm(delta, 2, axis=(1, 2)), 1e-300), 0
    )
    _exact(M, delta, raw)
    certified = _certified_upper(M, bounds.D, bounds.G)
    assert np.all(raw <= certified * (1 + 1e-7))
    # repeated real scalars stay repeated
    for b in structure.blocks:
        if b.kind == "real":
            values = np.real(np.diagonal(delta[:, b.slots, b.slots], axis1=1, axis2=2))
            assert np.allclose(values, values[:, :1], rtol=1e-12, atol=0)


def test_stacked_purely_real_rows_stay_exact():
    # Regression: rows of a stack that ran out of Newton steps on the real eigenvalue moved
    # after their last evaluation, and a perturbation that does not close the loop was kept
    # (at 1e5 rad/s a 'lower bound' 0.2706 above the true mu 0.2).
    omega = np.array([500.0, 560.0, 570.0, OMEGA_STAR, 580.0, 600.0, 650.0, 1e5])
    M = frequency_response(two_mass_spring(), omega)
    bounds = mu(M, [[-1, 0]] * 3)
    _exact(M, bounds.perturbation, bounds.lower)
    assert bounds.lower[-1] == pytest.approx(0.2, rel=1e-9)


def test_ascend_never_lowers_a_bound_and_keeps_it_exact():
    rng = np.random.default_rng(9)
    blocks = [[-1, 0], [-1, 0], [3, 3]]
    structure = block_structure(blocks)
    M = rng.normal(size=(30, 5, 5)) + 1j * rng.normal(size=(30, 5, 5))
    lower, delta = exact_lower_bound(M, structure)
    _exact(M, delta, lower)
    again, delta2 = ascend(M, structure, delta, lower)
    assert np.all(again >= lower)
    _exact(M, delta2, again)
    # from nothing (no perturbation given) it still finds exact ones
    fresh, delta3 = ascend(M, structure, np.zeros_like(delta), np.zeros(30))
    _exact(M, delta3, fresh)
    assert np.all(fresh > 0)


@pytest.mark.parametrize(
    "blocks", [[[-1, 0], [-1, 0], [3, 3]], [[-1, 0], [1, 1], [2, 2], [-1, 0]], [[-1, 0]] * 4]
)
def test_local_ascent_never_lowers_a_bound_and_stays_below_the_upper_bound(blocks):
    # the polish from the known perturbation and its orthant's vertex only (mu's last ascent on
    # rows within tol of the upper bound): exact, never below the bound given, never above a
    # certified upper bound (recomputed here from mu's D and G)
    rng = np.random.default_rng(len(blocks))
    structure = block_structure(blocks)
    n = structure.size
    M = rng.normal(size=(30, n, n)) + 1j * rng.normal(size=(30, n, n))
    M[15:] = M[15:].real + 0.05j * M[15:].imag
    bounds = mu(M, blocks)
    lower, delta = exact_lower_bound(M, structure)
    known = lower > 0
    polished, found = ascend(M[known], structure, delta[known], lower[known], local=True)
    assert np.all(polished >= lower[known])
    _exact(M[known], found, polished)
    certified = _certified_upper(M, bounds.D, bounds.G)[known]
    assert np.all(polished <= certified * (1 + 1e-7))


def test_tracked_eigenvalue_and_its_gradient():
    """The ascent's eigenvalue tracking (Rayleigh quotient iteration, eig where it does not
    converge): the eigenvalue of diag(q) M nearest the target, as numpy's eig finds it, and its
    gradient in q, checked by central differences."""
    from flexsat.robust.lower import _real_eigen

    rng = np.random.default_rng(3)
    S, n = 200, 4
    Mrr = rng.normal(size=(S, n, n)) + 1j * rng.normal(size=(S, n, n))
    Mrr[0] = 0.0  # no eigenvalue to track: eig's zero
    q = rng.uniform(-1, 1, size=(S, n))
    collect = np.eye(n)
    ev = np.linalg.eigvals(q[:, :, None] * Mrr)
    nearest = ev[np.arange(S), rng.integers(0, n, S)]
    target = nearest * (1 + 0.01 * rng.normal(size=S))
    lam, grad = _real_eigen(Mrr, q, collect, target)
    reference = ev[np.arange(S), np.argmin(np.abs(ev - target[:, None]), axis=1)]
    assert np.allclose(lam, reference, rtol=1e-10, atol=1e-12)
    h = 1e-6
    for k in range(n):
        step = np.zeros(n)
        step[k] = h
        up, _ = _real_eigen(Mrr, q + step, collect, lam)
        down, _ = _real_eigen(Mrr, q - step, collect, lam)
        assert np.allclose(grad[1:, k], (up - down)[1:] / (2 * h), rtol=1e-5, atol=1e-6)


def test_top_eigenpair_of_3_by_3_matches_eig():
    """The closing's dominant eigenpair of 3 x 3 matrices in closed form against LAPACK's
    ``eig``: the eigenvalue of largest modulus, its right eigenvector (up to a scalar) and the
    left one normalised to w . v = 1, also for rank one and entries of 1e-150 and 1e150; the
    degenerate rows (a zero matrix, a defective eigenvalue, a tie in modulus, a double top
    eigenvalue) fall back to ``eig``."""
    from flexsat.robust.lower import _left_eigenvector, _top_eigenpair, _top_eigenpair_3

    rng = np.random.default_rng(11)
    S = 400
    A = rng.normal(size=(S, 3, 3)) + 1j * rng.normal(size=(S, 3, 3))
    A[0] = 0.0
    A[1] = [[2, 1, 0], [0, 2, 0], [0, 0, 1]]  # defective top eigenvalue
    A[2] = np.diag([1.0, -1.0, 0.5])  # a tie in modulus
    A[3] = np.diag([3.0, 3.0, 1.0])  # a double top eigenvalue
    A[4] = np.outer([1.0, 2.0, 1j], [0.5, -1.0, 2.0])  # rank one
    A[5] *= 1e-150
    A[6] *= 1e150
    A[7:100] = np.diag([1.0, 0.3, 0.2 + 0.1j]) + 1e-6 * A[7:100]  # a near-diagonal cluster
    lam, right, left = _top_eigenpair(A)
    _, _, _, closed = _top_eigenpair_3(A)
    assert not np.any(closed[:4])  # the degenerate rows went to eig
    assert np.all(closed[4:7])
    assert np.mean(closed) > 0.9
    ev, V = np.linalg.eig(A)
    k = np.argmax(np.abs(ev), axis=1)
    idx = np.arange(S)
    ref, ref_right, ref_left = ev[idx, k], V[idx, :, k], _left_eigenvector(V, k)
    scale = np.linalg.norm(A, axis=(1, 2))
    assert np.all(np.abs(lam - ref) <= 1e-13 * scale)
    # the projector v w is independent of the eigenvector's scaling
    P, Pref = right[:, :, None] * left[:, None, :], ref_right[:, :, None] * ref_left[:, None, :]
    size = np.maximum(np.max(np.abs(Pref), axis=(1, 2)), 1e-300)
    assert np.all(np.max(np.abs(P - Pref), axis=(1, 2)) <= 1e-10 * size)
    assert np.allclose(np.abs(np.sum(right * np.conj(right), axis=1)), 1.0)
    # the residuals, independently of eig
    res = np.einsum("sij,sj->si", A, right) - lam[:, None] * right
    assert np.all(np.linalg.norm(res, axis=1) <= 1e-13 * scale)


def test_eigenpairs_of_2_by_2_match_eig():
    """The closed-form eigen-decomposition of 2 x 2 matrices (the real-part-alone candidate of
    two real scalars) against LAPACK's ``eig``: both eigenvalues, the projectors v w of the
    right and left eigenvectors (w = rows of V^-1), also for real matrices with a complex pair
    (the positive imaginary part first, as ``eig``), a near-zero eigenvalue and entries of
    1e-150 and 1e150; the degenerate rows (zero, a multiple of I, defective, a near-double
    eigenvalue) are flagged for ``eig``."""
    from flexsat.robust.lower import _eigen_2, _left_eigenvector, _real_candidate

    rng = np.random.default_rng(5)
    S = 600
    A = rng.normal(size=(S, 2, 2)) + 1j * rng.normal(size=(S, 2, 2))
    A[:200] = A[:200].real  # real: many complex pairs
    A[0], A[1], A[2] = 0.0, 3 * np.eye(2), [[1.0, 1.0], [0.0, 1.0]]
    A[3] = [[1.0, 1e-9], [0.0, 1.0 + 1e-9]]  # near-double
    A[4] = [[1.0, 2.0], [2.0, 4.0 + 1e-12]]  # an eigenvalue near 0
    A[5] *= 1e-150
    A[6] *= 1e150
    lam, V, W, ok = _eigen_2(A)
    assert not np.any(ok[:4])
    assert np.all(ok[4:])
    ev, VV = np.linalg.eig(A)
    scale = np.linalg.norm(A, axis=(1, 2))
    # the same eigenvalues (paired by nearness), and eig's order on real matrices' pairs
    near = np.argmin(np.abs(ev[:, :, None] - lam[:, None, :]), axis=2)
    paired = np.take_along_axis(lam, near, axis=1)
    assert np.all(np.max(np.abs(paired - ev), axis=1)[4:] <= 1e-14 * scale[4:])
    pair = np.flatnonzero(np.abs(ev[:200, 0].imag) > 1e-3 * scale[:200])
    assert pair.size > 50
    assert np.all(lam[pair, 0].imag > 0) and np.all(ev[pair, 0].imag > 0)
    A, V, W, VV, lam, near, scale = (X[4:] for X in (A, V, W, VV, lam, near, scale))
    idx = np.arange(S - 4)
    for k in range(2):
        P = V[:, :, k, None] * W[:, None, k, :]
        j = near[:, k]
        Wref = np.linalg.inv(VV)
        Pref = VV[idx, :, j][:, :, None] * Wref[idx, j, :][:, None, :]
        err = np.max(np.abs(P - Pref), axis=(1, 2))
        assert np.all(err <= 1e-10 * np.maximum(np.max(np.abs(Pref), axis=(1, 2)), 1))
        # residuals and normalisation, independently of eig
        res = np.einsum("sij,sj->si", A, V[:, :, k]) - lam[:, k, None] * V[:, :, k]
        assert np.all(np.linalg.norm(res, axis=1) <= 1e-14 * scale)
        assert np.allclose(np.sum(W[:, k, :] * V[:, :, k], axis=1), 1.0)
    # the candidate chosen is eig's (up to the conjugate of a real matrix's pair)
    A = rng.normal(size=(S, 2, 2)) + 1j * rng.normal(size=(S, 2, 2))
    A[:200] = A[:200].real
    A[0], A[1] = 0.0, [[1.0, 1.0], [0.0, 1.0]]
    ev, VV = np.linalg.eig(A)
    scale = np.linalg.norm(A, axis=(1, 2))
    cand, right, left = _real_candidate(A)
    score = np.abs(ev) - 10 * np.abs(ev.imag)
    k = np.argmax(score, axis=1)
    ref = ev[np.arange(S), k]
    close = np.minimum(np.abs(cand - ref), np.abs(cand - np.conj(ref)))
    assert np.all(close <= 1e-13 * scale)
    ref_left = _left_eigenvector(VV, k)
    assert np.allclose(np.sum(left * right, axis=1)[np.any(ref_left != 0, axis=1)], 1.0)


def test_spike_skips_only_rows_without_a_peak_below_the_incumbent(monkeypatch):
    """The real-closing peaks 1 / Re mu_k of Dr Mrr are formed only where 1 / ||Dr Mrr||_F is
    not above the incumbent's size (every |mu_k| is at most the Frobenius norm): the same
    points, to the last bit, as with the eigenvalues of every row (the test off); and on rows
    both skipped and improved, so that the check is not vacuous."""
    from flexsat.robust import lower as L

    rng = np.random.default_rng(5)
    structure = block_structure([[-1, 0], [-1, 0], [1, 1]])
    S = 300
    M = rng.normal(size=(S, 3, 3)) + 1j * rng.normal(size=(S, 3, 3))
    parts = L._Parts(M, structure, None)
    q = rng.uniform(-1, 1, size=(S, 2))
    A = parts.Mrr * q[:, parts.real_owner][:, None, :]
    rho = np.abs(np.linalg.eigvals(A)).max(axis=1)
    point = L._Point(parts, q, rng.uniform(0.3, 3.0, S) / rho, None)
    found = L._spike(parts, point)
    monkeypatch.setattr(L, "_SPIKE_ROOM", np.inf)  # no row skipped
    every = L._spike(parts, point)
    for name in L._Point._FIELDS:
        assert np.array_equal(getattr(found, name), getattr(every, name), equal_nan=True)
    skipped = np.linalg.norm(A, axis=(1, 2)) * point.size * (1 + 1e-8) <= 1
    assert 20 < np.sum(skipped) < S - 20
    assert np.sum(found.size < point.size) > 20


def test_power_iteration_skips_the_real_candidate_only_where_it_cannot_win(monkeypatch):
    """The power iteration's real-part-alone candidate (lam / max |q_i| <= ||Mrr||_F) is formed
    only where the closings before it leave the best below ||Mrr||_F, and likewise the complex
    part alone (below ||Mcc||_F): the same bounds,
    perturbations and scalings, to the last bit, as with it formed on every row; on rows where
    it wins and rows where it was skipped, so that the check is not vacuous."""
    from flexsat.robust import lower as L

    rng = np.random.default_rng(7)
    structure = block_structure([[-1, 0], [-1, 0], [2, 2]])
    S, N = 400, 4
    M = rng.normal(size=(S, N, N)) + 1j * rng.normal(size=(S, N, N))
    M[: S // 2, :2, :2] *= 3.0  # a strong real part on half the rows: there it can win
    b0 = rng.normal(size=(S, N)) + 1j * rng.normal(size=(S, N))
    found = L._power_iteration(M, structure, b0, iterations=5)
    monkeypatch.setattr(L, "_ALONE_ROOM", np.inf)  # formed on every row
    every = L._power_iteration(M, structure, b0, iterations=5)
    for x, y in zip(found, every, strict=True):
        assert np.array_equal(x, y)
    lower, delta = found[0], found[1]
    real_only = (lower > 0) & (np.abs(delta[:, 2:, 2:]).sum(axis=(1, 2)) == 0)
    skipped = ~real_only & (np.linalg.norm(M[:, :2, :2], axis=(1, 2)) * (1 + 1e-8) < lower)
    assert np.sum(real_only) > 10
    assert np.sum(skipped) > 20
    # and the complex part alone (|lam| / max_k ||Qc_k|| <= ||Mcc||_F), skipped on some rows too
    assert np.sum(np.linalg.norm(M[:, 2:, 2:], axis=(1, 2)) * (1 + 1e-8) < lower) > 20


def _plain_iteration(Mb, structure, b, iterations):
    """The Young-Doyle iteration written plainly, every term of every block formed (the
    formulation of ``_iterate`` before its calls were cut): the reference for its last bit."""
    from flexsat.robust.lower import _TINY, _Slots
    from flexsat.robust.scalings import vector_norm

    S, N, _ = Mb.shape
    slots = _Slots(structure)
    kinds = np.array([blk.kind for blk in structure.blocks])
    is_real, is_rep, is_full = kinds == "real", kinds == "complex", kinds == "full"
    MbH = np.conj(np.swapaxes(Mb, -1, -2))
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    w = b.copy()
    qb = np.ones((S, len(kinds)))
    step, eps = N / 4.0, 100 * np.finfo(float).eps

    def norms(v):
        return np.sqrt(slots.sum(np.abs(v) ** 2))

    def unit(v):
        return v / np.maximum(vector_norm(v, 1, keepdims=True), _TINY)

    def coefficients(na, nw, wa, q, gain, phase):
        """One coefficient per block (full, repeated complex: complex only where there is
        one, real) and the real blocks' formula on every block (the values carried)."""
        on = np.where(na > eps * nw, nw / np.maximum(na, _TINY), 0)
        if is_rep.any():
            size = np.abs(wa)
            on = np.where(is_rep, np.where(size > eps, phase(wa) / np.maximum(size, eps), 0), on)
        real = np.clip(np.sign(q) * gain + step * np.real(wa), -1.0, 1.0)
        return np.where(is_real, real, on), real

    out = [np.zeros_like(b), np.zeros_like(b), np.zeros_like(b), np.zeros_like(qb)]
    rows, Mrun, MrunH = np.arange(S), Mb, MbH
    slot_full = is_full[slots.owner]
    nw = norms(w)
    for it in range(iterations):
        b_before = b
        a = unit((Mrun @ b[:, :, None])[:, :, 0])
        if it == 0:
            qb = np.real(slots.sum(np.conj(b) * a))
        na, nb = norms(a), norms(b)
        na_safe = na + (na <= eps * nb) * (nb + eps)
        gain = nb / na_safe
        on_w, qz = coefficients(na, nw, slots.sum(np.conj(w) * a), qb, gain, lambda x: x)
        z = slots.spread(on_w) * np.where(slot_full, a, w)
        w = unit((MrunH @ z[:, :, None])[:, :, 0])
        nw = norms(w)
        on_a, real = coefficients(nw, na, slots.sum(np.conj(w) * a), qz, gain, np.conj)
        qb = real if is_real.any() else qb  # (carried only with real blocks)
        b = slots.spread(on_a) * np.where(slot_full, w, a)
        if it % 10 == 9:
            moving = np.abs(b - b_before).max(axis=1) >= 1e-9
            for full, part in zip(out, (a, b, w, qb), strict=True):
                full[rows[~moving]] = part[~moving]
            rows, a, b, w, qb = rows[moving], a[moving], b[moving], w[moving], qb[moving]
            Mrun, MrunH, nw = Mrun[moving], MrunH[moving], nw[moving]
            if rows.size == 0:
                break
    for full, part in zip(out, (a, b, w, qb), strict=True):
        full[rows] = part
    return out


@pytest.mark.parametrize(
    "blocks",
    [
        [[-1, 0], [-1, 0], [-1, 0]],
        [[1, 1], [2, 0], [1, 1]],
        [[3, 3], [-1, 0], [-1, 0]],
        [[-1, 0], [1, 1], [2, 2], [-1, 0]],
        [[-2, 0], [3, 0], [2, 3]],
    ],
)
def test_power_iteration_is_the_plain_iteration_to_the_last_bit(blocks):
    """``_iterate`` (its calls cut: constants, products and guards formed once or only where
    they act) gives the plain formulation's vectors and real values to the last bit, on few
    rows and many, with rows leaving at every test (some matrices nearly rank one converge
    within 10 steps) and rows running all the steps."""
    from flexsat.robust import lower as L

    structure = block_structure(blocks)
    N = structure.size
    rng = np.random.default_rng(len(blocks) + N)
    for S in (1, 3, 40):
        M = rng.normal(size=(S, N, N)) + 1j * rng.normal(size=(S, N, N))
        u = rng.normal(size=(S, N, 1)) + 1j * rng.normal(size=(S, N, 1))
        M[::3] = u[::3] @ np.conj(np.swapaxes(u[::3], 1, 2)) + 1e-3 * M[::3]
        b0 = rng.normal(size=(S, N)) + 1j * rng.normal(size=(S, N))
        fast = L._iterate(M, structure, L._Slots(structure), b0, 80)
        plain = _plain_iteration(M, structure, b0, 80)
        for x, y in zip(fast, plain, strict=True):
            assert np.array_equal(x, y)
