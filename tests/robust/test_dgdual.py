"""The dual certificate of the D-G bound (flexsat.robust.dgdual): a lower bound on the D-G
optimum that is never above a certified upper bound, and proves the optimum where it is known
analytically."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from flexsat.robust import block_structure, mu
from flexsat.robust.dgdual import dual_lower_bound
from flexsat.robust.gevp import final_level
from flexsat.robust.scalings import Scalings

_mu = importlib.import_module("flexsat.robust.mu")


def _random(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.normal(size=shape) + 1j * rng.normal(size=shape)


def _dual_of(M: np.ndarray, basis: Scalings, D: np.ndarray, G: np.ndarray, upper: np.ndarray):
    """The best dual bound among final_level's dual points just below the bound ``upper``."""
    duals, *_ = final_level(M, basis, D, G, (upper * (1 - 3e-6)) ** 2, 1e-4, 0.05)
    return np.max([dual_lower_bound(M, basis, W) for W in duals], axis=0)


@pytest.mark.parametrize(
    "blocks", [[[1, 1], [1, 1], [1, 1], [1, 1]], [[2, 2], [1, 1], [1, 1]], [[1, 1], [3, 3]]]
)
def test_rank_one_matrices_prove_the_known_optimum(blocks: list[list[int]]) -> None:
    """M = a b^H with complex scalar and full blocks: mu(M) = sum over blocks of
    ||a_i|| ||b_i|| (a rank-one M: det(I - M Delta) = 1 - b^H Delta a), and the D bound is
    exact for rank-one matrices (d_i^2 = ||b_i|| / ||a_i||), so beta* = mu^2; the certificate
    proves it to 1e-5 from mu's own scalings, and never claims more."""
    rng = np.random.default_rng(11)
    structure = block_structure(blocks, (sum(b[0] for b in blocks),) * 2)
    N = structure.size
    basis = Scalings(structure, hermitian=True)
    S = 6
    a, b = _random(rng, (S, N)), _random(rng, (S, N))
    M = a[:, :, None] * np.conj(b[:, None, :])
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    # mu = sum_i ||a_i|| ||b_i|| / (||a|| ||b||) for the normalised M
    scale = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    exact = (
        sum(
            np.linalg.norm(a[:, blk.slots], axis=1) * np.linalg.norm(b[:, blk.slots], axis=1)
            for blk in structure.blocks
        )
        / scale
    )
    bounds = mu(M, blocks, tol=1e-8)
    assert bounds.upper == pytest.approx(exact, rel=1e-6)
    gamma = _dual_of(M, basis, bounds.D, bounds.G, bounds.upper)
    assert np.all(np.sqrt(gamma) <= exact * (1 + 1e-12))
    assert np.all(np.sqrt(gamma) >= exact * (1 - 1e-5))


def test_never_above_a_certified_bound_on_random_cases() -> None:
    """On random matrices of the repeated class structure (a repeated real scalar of 2 with
    full Hermitian G, a repeated complex scalar of 2, a complex scalar), ill-conditioned ones
    and near-rank-one ones among them: no dual point (final_level's, or a random definite one)
    claims beta* above mu's certified upper bound (each upper bound re-checked here), and the
    same for the diagonal layout against its own bound."""
    rng = np.random.default_rng(5)
    blocks = [[-2, 0], [2, 0], [1, 1]]
    S = 30
    M = _random(rng, (S, 5, 5))
    U, _, Vh = np.linalg.svd(M)
    sv = np.logspace(0, -rng.uniform(0, 8, size=(S, 1)), 5, axis=1)[..., 0]
    M[: S // 2] = (U * sv[:, None, :] @ Vh)[: S // 2]
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    bounds = mu(M, blocks)
    certified = np.sqrt(_mu._certify(M, bounds.D, bounds.G, bounds.upper**2))
    assert np.all(np.isfinite(certified))
    full = Scalings(bounds.structure, hermitian=True)
    diagonal = Scalings(bounds.structure, hermitian=False)
    gamma = _dual_of(M, full, bounds.D, bounds.G, bounds.upper)
    assert np.all(np.sqrt(gamma) <= certified * (1 + 1e-12))
    assert np.any(gamma > 0)
    X = _random(rng, (S, 5, 5))
    W = X @ np.conj(np.swapaxes(X, 1, 2))
    assert np.all(np.sqrt(dual_lower_bound(M, full, W)) <= certified * (1 + 1e-12))
    # the diagonal layout's: below its own certified bound (its optimum is at least the full
    # one's, fewer scalings)
    split = mu(M, blocks, scalings="diagonal")
    split_certified = np.sqrt(_mu._certify(M, split.D, split.G, split.upper**2))
    gamma = _dual_of(M, diagonal, split.D, split.G, split.upper)
    assert np.all(np.sqrt(gamma) <= split_certified * (1 + 1e-12))
    assert np.all(np.sqrt(dual_lower_bound(M, diagonal, W)) <= split_certified * (1 + 1e-12))


def test_rejects_what_proves_nothing() -> None:
    """Zero where W is not definite, not finite, or violates nothing it can repair: the
    identity on one repeated complex scalar proves only sigma_min(M)^2 (Z - gamma I >= 0 with
    Z = M M^H / N), and a singular W proves nothing."""
    rng = np.random.default_rng(2)
    M = _random(rng, (3, 3, 3))
    basis = Scalings(block_structure([[3, 0]], (3, 3)), hermitian=True)
    eye = np.broadcast_to(np.eye(3, dtype=complex), M.shape)
    gamma = dual_lower_bound(M, basis, eye)
    smallest = np.linalg.svd(M, compute_uv=False)[:, -1] ** 2
    assert gamma == pytest.approx(smallest, rel=1e-8)
    assert np.all(gamma <= smallest)
    rho = np.max(np.abs(np.linalg.eigvals(M)), axis=1)
    assert np.all(gamma <= rho**2)
    v = _random(rng, (3, 3))
    singular = v[:, :, None] * np.conj(v[:, None, :])
    assert np.all(dual_lower_bound(M, basis, singular) == 0)
    bad = eye.copy()
    bad[0, 0, 0] = np.nan
    assert dual_lower_bound(M, basis, bad)[0] == 0
