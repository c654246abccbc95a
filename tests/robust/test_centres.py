"""The method of centres' barrier terms gathered from entries (flexsat.robust.centres) against the
dense formula tr(W dZ_k), tr(W dZ_k W dZ_l) built from every basis matrix, and the method's
bounds on both paths."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy.linalg import eigh

from flexsat.robust import block_structure, centres, mu
from flexsat.robust.scalings import Scalings, hermitian

# every block class: real and complex scalars, repeated real and complex scalars, full blocks
# (square and not), mixed, and the drive angle's structure (with a full performance block)
_STRUCTURES = [
    [[-1, 0], [-1, 0], [-1, 0]],
    [[1, 1], [1, 1], [1, 1]],
    [[-3, 0], [-2, 0]],
    [[3, 0], [2, 0]],
    [[2, 2], [2, 3], [1, 1]],
    [[-3, 0], [2, 0], [2, 2], [1, 1], [-1, 0]],
    [[-2, 0], [-8, 0]],
    [[-2, 0], [-8, 0], [3, 13]],
]


def _derivatives(M, D, G, lev):
    """dZ_k of Z = lev D - M^H D M - j (G M - M^H G) for every basis matrix, (S, K, N, N)."""
    MH = np.conj(np.swapaxes(M, -1, -2))
    dD = lev[:, None, None, None] * D[None] - MH[:, None] @ D[None] @ M[:, None]
    dG = -1j * (G[None] @ M[:, None] - MH[:, None] @ G[None])
    return np.concatenate([dD, dG], axis=1)


def _dense(W, dZ):
    """-tr(W dZ_k) and tr(W dZ_k W dZ_l), the definitions, one matrix product each."""
    P = W[:, None] @ dZ
    grad = -np.real(np.einsum("skii->sk", P))
    hess = np.real(np.einsum("skij,slji->skl", P, P))
    return grad, hess


def _positive(rng, S, N):
    A = rng.normal(size=(S, N, N)) + 1j * rng.normal(size=(S, N, N))
    return hermitian(A @ np.conj(np.swapaxes(A, 1, 2))) + 0.1 * np.eye(N)


@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
@pytest.mark.parametrize("blocks", _STRUCTURES, ids=str)
def test_entry_terms_equal_the_dense_formula(blocks, full):
    rng = np.random.default_rng(len(str(blocks)) + full)
    basis = Scalings(block_structure(blocks), hermitian=full)
    N, S = basis.size, 3
    D, G = basis.dense_d(), basis.dense_g()
    terms = centres._EntryTerms(D, G)
    assert terms.supported
    M = rng.normal(size=(S, N, N)) + 1j * rng.normal(size=(S, N, N))
    if all(r < 0 for r, _ in blocks):
        M = M.real.astype(complex)
    lev = rng.uniform(0.3, 3.0, S)
    W = np.linalg.inv(_positive(rng, S, N))
    grad, hess = terms.terms(hermitian(W), M, lev)
    ref_grad, ref_hess = _dense(hermitian(W), _derivatives(M, D, G, lev))
    assert np.max(np.abs(grad - ref_grad)) <= 1e-10 * np.max(np.abs(ref_grad))
    assert np.max(np.abs(hess - ref_hess)) <= 1e-10 * np.max(np.abs(ref_hess))
    # and the module's own dense path (the one kept for small structures) agrees
    Z = np.linalg.inv(W)
    own_grad, own_hess = centres._log_det_terms(hermitian(Z), _derivatives(M, D, G, lev))
    assert np.max(np.abs(own_hess - ref_hess)) <= 1e-10 * np.max(np.abs(ref_hess))
    assert np.max(np.abs(own_grad - ref_grad)) <= 1e-10 * np.max(np.abs(ref_grad))


@pytest.mark.parametrize("full", [True, False], ids=["full", "diagonal"])
@pytest.mark.parametrize("blocks", _STRUCTURES, ids=str)
def test_positivity_terms_equal_the_dense_formula(blocks, full):
    # -log det D(x) over every block at once (D block diagonal) against dZ_k = E_k
    rng = np.random.default_rng(3 + len(str(blocks)) + full)
    basis = Scalings(block_structure(blocks), hermitian=full)
    S, D = 3, basis.dense_d()
    x = np.tile(basis.d_coordinates(np.eye(basis.size, dtype=complex)[None]), (S, 1))
    x = x + 0.05 * rng.normal(size=x.shape)
    Dx = hermitian(np.einsum("sk,kij->sij", x, D))
    assert np.all(np.linalg.eigvalsh(Dx)[:, 0] > 0)
    grad, hess = centres._EntryTerms(D, G=D[:0], plain=True).terms(hermitian(np.linalg.inv(Dx)))
    ref_grad, ref_hess = _dense(hermitian(np.linalg.inv(Dx)), np.broadcast_to(D, (S, *D.shape)))
    assert np.max(np.abs(grad - ref_grad)) <= 1e-10 * np.max(np.abs(ref_grad))
    assert np.max(np.abs(hess - ref_hess)) <= 1e-10 * np.max(np.abs(ref_hess))
    # _Basis.positivity_terms (with the G radius term) is the same on both paths
    both = centres._Basis(basis)
    radius2 = np.full(S, 1e8)
    xg = np.concatenate([x, 0.1 * rng.normal(size=(S, basis.n_g))], axis=1)
    both.sparse = False
    g1, h1 = both.positivity_terms(xg, radius2)
    both.sparse, both.positivity = True, centres._EntryTerms(D, D[:0], plain=True)
    g2, h2 = both.positivity_terms(xg, radius2)
    assert np.max(np.abs(g2 - g1)) <= 1e-10 * np.max(np.abs(g1))
    assert np.max(np.abs(h2 - h1)) <= 1e-10 * np.max(np.abs(h1))


def _bound_at(M, D, G):
    """The largest lambda with det(A - lambda D) = 0, A = M^H D M + j (G M - M^H G) (scipy)."""
    MH = np.conj(np.swapaxes(M, -1, -2))
    A = hermitian(MH @ D @ M + 1j * (G @ M - MH @ G))
    return np.array(
        [eigh(a, hermitian(d), eigvals_only=True)[-1] for a, d in zip(A, D, strict=True)]
    )


@pytest.mark.parametrize("blocks", [[[3, 0], [2, 2]], [[-3, 0], [-2, 0]]], ids=str)
def test_both_paths_of_the_method_of_centres(blocks, monkeypatch):
    # the same method on both paths. Without G scalings (complex blocks) rounding stays small
    # and the bounds agree to ~1e-12. With G (real blocks) each recentred level amplifies
    # rounding ~1000 times (the paths differ by 1e-15 after one level, 6e-9 after four), and
    # after 40 levels the dense path itself moves by up to 60 % under a 1e-16 relative change of
    # M: there each bound is checked by its own certificate only
    rng = np.random.default_rng(11)
    basis = Scalings(block_structure(blocks))
    N, S = basis.size, 6
    M = rng.normal(size=(S, N, N)) + 1j * rng.normal(size=(S, N, N))
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    g0, lower = np.zeros((S, basis.n_g)), np.zeros(S)
    found = {}
    for name, above in (("dense", np.inf), ("entries", 0.0)):
        monkeypatch.setattr(centres, "_SPARSE_ABOVE", above)
        assert centres._Basis(basis).sparse == (name == "entries")
        bound, D, G = centres.minimise_by_centres(M, basis, g0, lower, 1e-6, 40)
        assert np.all(np.isfinite(bound)) and np.all(bound > 0)
        # the returned scalings prove the returned bound (the LMI A <= bound D) up to the
        # rounding of the recentring, which grows with |G| (~1e4 here: ~1e-8 on both paths;
        # mu certifies its candidates again)
        proved = _bound_at(M, D, G)
        assert np.all(proved <= bound * (1 + 1e-6))
        assert np.all(proved >= bound * (1 - 1e-4))
        found[name] = bound
    if basis.n_g == 0:
        rel = np.abs(found["entries"] - found["dense"]) / found["dense"]
        assert np.max(rel) <= 1e-12


def test_mu_on_the_entries_path_matches_the_dense_path(monkeypatch):
    # mu of a stack with a repeated complex scalar of 4 beside a full block, each path forced:
    # the bounds (each certified inside mu) agree beyond rounding
    rng = np.random.default_rng(5)
    blocks = [[4, 0], [2, 2]]
    M = rng.normal(size=(8, 6, 6)) + 1j * rng.normal(size=(8, 6, 6))
    calls = []
    original = centres._EntryTerms.terms

    def counted(self, *args):
        calls.append(len(args[0]))
        return original(self, *args)

    monkeypatch.setattr(centres._EntryTerms, "terms", counted)
    # (the centres only: Dinkelbach's method, which settles these rows before them, is off)
    monkeypatch.setattr(importlib.import_module("flexsat.robust.mu"), "_DINKELBACH_SIZE", 0)
    bounds = {}
    for name, above in (("dense", np.inf), ("entries", 0.0)):
        monkeypatch.setattr(centres, "_SPARSE_ABOVE", above)
        bounds[name] = mu(M, blocks, tol=1e-6)
        assert bool(calls) == (name == "entries")
    assert np.allclose(bounds["entries"].upper, bounds["dense"].upper, rtol=1e-9, atol=0)
    assert np.allclose(bounds["entries"].lower, bounds["dense"].lower, rtol=1e-9, atol=0)
