"""Property test: mu's upper bound against slycot's AB13MD over random cases of every class.

A small seeded sample of benchmarks/mu_classes.py (the generator bench_mu.py --classes runs at
>= 500 cases per class): pure real, pure complex scalar, repeated scalars, full blocks, mixed,
and large structures (N = 9 to 21, half the sample: AB13MD is slow there);
matrices Gaussian, real, ill-conditioned up to 1e8, rank one, nilpotent, near a multiple of a
unitary, scaled 1e-3..1e3 by rows and columns, and lightly damped responses. Per class: no
exception, inf, nan or lower > upper, and the upper bound at most 0.1 % above AB13MD's (on the
nearest structure AB13MD accepts: repeated scalars split, non-square blocks padded).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("slycot")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import mu_classes

from flexsat.robust import mu

CASES = 24


def _worst(comparison: mu_classes.Comparison) -> str:
    rel = comparison.rel_above
    k = int(np.argmax(rel))
    return f"{comparison.kinds[k]} {comparison.blocks[k]}: {rel[k]:.3e} above AB13MD"


@pytest.mark.parametrize("cls", (*mu_classes.CLASSES, mu_classes.LARGE))
def test_upper_bound_is_within_0_1_percent_of_ab13md(cls):
    c = mu_classes.compare(cls, CASES if cls != mu_classes.LARGE else CASES // 2, seed=2026)
    assert not np.any(c.bad)
    assert np.all(c.lower <= c.upper)
    assert np.max(c.rel_above) <= 1e-3, _worst(c)


@pytest.mark.parametrize(
    ("name", "scalars"), [("real5_damped_seed21", 5), ("real4_damped_seed25", 4)]
)
def test_a_face_of_the_scalings_does_not_stall_the_bound(name, scalars):
    """Issue 11, mu_classes seed 21 case 39 (five real scalars) and seed 25 case 423 (four),
    both lightly damped responses (stored): every stage recentred at its current point
    (Newton's method, the recentred Dinkelbach levels, the method of centres) stalled near a
    face of the scalings' cone, a D block many decades below the others (D_4 / trace D ~ 1e-20
    on the four scalars), where the bound tends to a limit above the optimum. The upper bounds
    were 0.32 % and 0.43 % above AB13MD's certified bound (0.0396755 against 0.0395504,
    0.1198886 against 0.1193761; the second one still 0.375 % above at tol = 1e-8). Now within
    0.1 % of it (AB13MD solves the same D-G problem, so the optimum is at or below its bound),
    certified: the LMI holds with the returned D > 0, G at the upper bound (numpy's eigvalsh),
    and the lower bound is below it."""
    M = np.load(Path(__file__).resolve().parents[1] / "data" / "mu" / f"{name}.npy")
    blocks = [[-1, 0]] * scalars
    reference, certified = mu_classes.ab13md_bound(M, blocks)
    assert certified
    b = mu(M, blocks)
    assert not b.exact
    upper = float(b.upper)
    assert upper <= reference * (1 + 1e-3), f"{upper / reference - 1:.3e} above AB13MD"
    assert float(b.lower) <= upper
    D, G = b.D, b.G
    # (one D and one G parameter per real scalar)
    assert np.all(D == np.diag(np.diag(D))) and np.all(G == np.diag(np.diag(G)))
    assert np.linalg.eigvalsh(0.5 * (D + D.conj().T))[0] > 0
    beta = upper * (1 + 1e-7)
    F = M.conj().T @ D @ M + 1j * (G @ M - M.conj().T @ G) - beta**2 * D
    assert np.linalg.eigvalsh(0.5 * (F + F.conj().T))[-1] <= 1e-9 * np.linalg.norm(D, 2)


def _block_diagonal(X: np.ndarray, sizes: list[int]) -> bool:
    """X zero outside the diagonal blocks of the given sizes."""
    mask = np.zeros(X.shape, dtype=bool)
    start = 0
    for r in sizes:
        mask[start : start + r, start : start + r] = True
        start += r
    return bool(np.all(X[~mask] == 0))


@pytest.mark.parametrize("case", ["seed13_case430", "seed14_case134"])
@pytest.mark.parametrize("scalings", ["diagonal", "full"])
def test_badly_scaled_repeated_scalars_reach_ab13md(case, scalings):
    """Issue 11's class generator, fresh seeds 13 (case 430: three repeated real scalars of 2)
    and 14 (case 134: real 3, complex 2, real 3), matrices of kind "scaled" (rows and columns
    scaled by 1e-3..1e3; stored). AB13MD's certified bound is that of the split structure,
    i.e. of the diagonal scalings, which the full Hermitian ones contain, so both solves must
    end at or below it. They stalled 1.3x-3.7x above (seed 13: 0.408 diagonal, 0.240 full
    against 0.1818; seed 14: 115.3 and 169.9 against 45.70): the cluster stage's Newton split
    took a point near a face of the scalings' cone (D entries 1e-6 of the largest) for the
    optimum, and the escape's fixed coordinates, the balancing by block, cannot undo scalings
    that differ within a repeated block. Certified as in the test above: D > 0 with the
    layout's pattern, the LMI negative semidefinite at the upper bound, lower <= upper."""
    data = np.load(Path(__file__).resolve().parents[1] / "data" / "mu" / "repeated_scaled_dg.npz")
    M, blocks = data[case], data[case + "_blocks"].tolist()
    reference, certified = mu_classes.ab13md_bound(M, blocks)
    assert certified
    b = mu(M, blocks, scalings="diagonal") if scalings == "diagonal" else mu(M, blocks)
    assert not b.exact
    upper = float(b.upper)
    assert upper <= reference * (1 + 1e-3), f"{upper / reference - 1:.3e} above AB13MD"
    assert float(b.lower) <= upper
    D, G = b.D, b.G
    sizes = [1] * M.shape[0] if scalings == "diagonal" else [abs(r) for r, _ in blocks]
    assert _block_diagonal(D, sizes) and _block_diagonal(G, sizes)
    # (G only on the real scalars)
    real = np.concatenate([np.full(abs(r), r < 0) for r, _ in blocks])
    assert np.all(G[~real] == 0) and np.all(G[:, ~real] == 0)
    assert np.linalg.eigvalsh(0.5 * (D + D.conj().T))[0] > 0
    beta = upper * (1 + 1e-7)
    F = M.conj().T @ D @ M + 1j * (G @ M - M.conj().T @ G) - beta**2 * D
    assert np.linalg.eigvalsh(0.5 * (F + F.conj().T))[-1] <= 1e-9 * np.linalg.norm(D, 2)
