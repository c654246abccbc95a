"""Random mu problems of every class, and slycot's AB13MD as the reference on each.

One generator for ``tests/robust/test_classes.py`` (a small seeded sample in CI),
``tests/fuzz/test_mu_fuzz.py`` and ``benchmarks/bench_mu.py --classes`` (>= 500 cases per class).

Structure classes (``CLASSES``):

- ``real``: 2-5 real scalars;
- ``complex``: 2-5 complex scalars;
- ``repeated``: repeated real and complex scalars, at least one of multiplicity r >= 2;
- ``full``: 2-3 full complex blocks, square and not, at least one larger than 1 x 1;
- ``mixed``: real scalars, complex scalars and a full block.

Beyond those (``LARGE``, not in ``CLASSES``): ``large``, the size of a spacecraft's LFT with a
performance channel, N = 9 to 21: two or three real scalars repeated 2 or 3 times (physical
parameters), a complex square block of 2 or 3 and a non-square full block of 2-3 x 3-9 (the
eosat study's robust-performance structure is one of them); its timing stack has 100
frequencies (AB13MD takes ~0.1 s a matrix at this size, flexsat's stack ~0.12 s a row).

Matrix kinds (``KINDS``), for every class: complex Gaussian, real Gaussian, ill-conditioned
(condition number 1e2 to 1e8), rank one, nilpotent, near a multiple of a unitary matrix (repeated
singular values), entries scaled from 1e-6 to 1e6 (row and column scalings of 1e-3 to 1e3), and
a few frequencies of a lightly damped system's response.

The reference is AB13MD's D-G upper bound on the nearest structure it accepts (real scalars,
complex square blocks): a repeated scalar delta I_r is split into r scalars (the split structure
contains the repeated one and its scalings are among the repeated block's, so its bound is an
upper bound on the repeated structure's own D-G bound, and equal to its bound with diagonal
scalings), a non-square full block is padded square (which changes neither mu nor the bound).
AB13MD is always called cold (a warm start can hang with real blocks) and on a 1 x 1 real
structure it returns 0 instead of |Z| (slycot's documentation), so those are computed exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import control
import numpy as np
from threadpoolctl import threadpool_limits

from flexsat.robust import block_structure

CLASSES = ("real", "complex", "repeated", "full", "mixed")
LARGE = "large"
# bounds below FLOOR ||M||_F count as zero when comparing (see Comparison.rel_above)
FLOOR = 1e-6
KINDS = ("gaussian", "real", "ill", "rank_one", "nilpotent", "unitary", "scaled", "damped")


@dataclass(frozen=True)
class Case:
    """A stack of matrices sharing one structure.

    Attributes
    ----------
    blocks : list of [r, c]
        The structure (mussv convention).
    matrices : ndarray, shape (k, n_out, n_in)
        The matrices.
    kinds : tuple of str
        The kind of each matrix.
    """

    blocks: list[list[int]]
    matrices: np.ndarray
    kinds: tuple[str, ...]


def structure(cls: str, rng: np.random.Generator) -> list[list[int]]:
    """A random block structure of a class."""
    if cls == "real":
        return [[-1, 0]] * int(rng.integers(2, 6))
    if cls == "complex":
        return [[1, 1]] * int(rng.integers(2, 6))
    if cls == "repeated":
        blocks = [[int(rng.choice([-1, 1])) * int(rng.integers(2, 4)), 0]]
        for _ in range(int(rng.integers(0, 3))):
            r = int(rng.integers(1, 4))
            blocks.append([int(rng.choice([-1, 1])) * r, 0] if r > 1 else [1, 1])
        rng.shuffle(blocks)
        return blocks
    if cls == "full":
        blocks = [[int(rng.integers(2, 4)), int(rng.integers(1, 4))]]
        blocks += [
            [int(rng.integers(1, 4)), int(rng.integers(1, 4))] for _ in range(rng.integers(1, 3))
        ]
        rng.shuffle(blocks)
        return blocks
    if cls == "mixed":
        blocks = [[-1, 0]] * int(rng.integers(1, 3)) + [[1, 1]] * int(rng.integers(1, 3))
        blocks.append([int(rng.integers(2, 4))] * 2)
        rng.shuffle(blocks)
        return blocks
    if cls == LARGE:
        blocks = [[-int(rng.integers(2, 4)), 0] for _ in range(int(rng.integers(2, 4)))]
        p = int(rng.integers(2, 4))
        blocks += [[p, p], [int(rng.integers(2, 4)), int(rng.integers(3, 10))]]
        rng.shuffle(blocks)
        return blocks
    raise ValueError(f"class {cls!r}: must be one of {(*CLASSES, LARGE)}")


def _unitary(n: int, rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)))
    return Q * (np.diag(R) / np.abs(np.diag(R)))


def matrix(kind: str, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """One random matrix of a kind (square kinds on a non-square shape are cut from a square
    one)."""
    rows, cols = shape
    n = max(rows, cols)
    if kind == "gaussian":
        M = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
    elif kind == "real":
        M = rng.normal(size=(n, n)) + 0j
    elif kind == "ill":
        sv = np.logspace(0, -rng.uniform(2, 8), n)
        M = _unitary(n, rng) @ np.diag(sv) @ _unitary(n, rng)
    elif kind == "rank_one":
        a, b = (rng.normal(size=n) + 1j * rng.normal(size=n) for _ in range(2))
        M = np.outer(a, np.conj(b))
    elif kind == "nilpotent":
        M = np.triu(rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)), 1)
        if rng.random() < 0.5:
            T = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
            M = T @ M @ np.linalg.inv(T)
        elif rng.random() < 0.5:
            M = np.triu(np.ones((n, n)), 1) + 0j
    elif kind == "unitary":
        M = rng.uniform(0.5, 2) * _unitary(n, rng)
        M = M + 1e-3 * rng.normal(size=(n, n)) * (rng.random() < 0.5)
    elif kind == "scaled":
        left, right = (10.0 ** rng.uniform(-3, 3, size=n) for _ in range(2))
        M = left[:, None] * (rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))) * right
    elif kind == "damped":
        M = damped_stack((n, n), np.array([rng.uniform(0.3, 30.0)]), int(rng.integers(1 << 30)))[0]
    else:
        raise ValueError(f"kind {kind!r}: must be one of {KINDS}")
    return M[:rows, :cols] * 10.0 ** rng.uniform(-2, 2)


def damped_system(shape: tuple[int, int], seed: int, modes: int = 10) -> control.StateSpace:
    """A lightly damped system (modes 0.5-50 rad/s, damping 0.5-2 %) with ``shape`` outputs x
    inputs, fixed by the seed."""
    rng = np.random.default_rng(seed)
    rows, cols = shape
    w = np.logspace(np.log10(0.5), np.log10(50.0), modes)
    zeta = rng.uniform(0.005, 0.02, size=modes)
    A = np.zeros((2 * modes, 2 * modes))
    for i in range(modes):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0, 1], [-(w[i] ** 2), -2 * zeta[i] * w[i]]]
    B = np.zeros((2 * modes, cols))
    B[1::2] = rng.normal(size=(modes, cols))
    C = np.zeros((rows, 2 * modes))
    C[:, 0::2] = rng.normal(size=(rows, modes)) * w
    C[:, 1::2] = rng.normal(size=(rows, modes))
    return control.ss(A, B, C, 0.1 * rng.normal(size=(rows, cols)))


def damped_stack(shape: tuple[int, int], omega: np.ndarray, seed: int) -> np.ndarray:
    """The frequency response (len(omega), rows, cols) of :func:`damped_system`."""
    from flexsat.robust import frequency_response

    return frequency_response(damped_system(shape, seed), omega)


def shape_of(blocks: list[list[int]]) -> tuple[int, int]:
    """(n_out, n_in) of M for a structure."""
    s = block_structure(blocks)
    return s.n_out, s.n_in


def cases(cls: str, count: int, seed: int, per_structure: int = 8) -> list[Case]:
    """``count`` random matrices of a class, in stacks of ``per_structure`` sharing a
    structure, every kind in turn."""
    rng = np.random.default_rng([seed, (*CLASSES, LARGE).index(cls)])
    out = []
    made = 0
    while made < count:
        blocks = structure(cls, rng)
        k = min(per_structure, count - made)
        kinds = tuple(KINDS[(made + i) % len(KINDS)] for i in range(k))
        out.append(Case(blocks, np.array([matrix(t, shape_of(blocks), rng) for t in kinds]), kinds))
        made += k
    return out


def class_stack(cls: str, n_omega: int = 1000, seed: int = 0) -> tuple[list[list[int]], np.ndarray]:
    """The class's timing problem: a fixed structure and the response of a lightly damped
    system at ``n_omega`` frequencies from 0.1 to 100 rad/s (``LARGE``: the eosat study's
    robust-performance structure)."""
    fixed = {
        "real": [[-1, 0], [-1, 0], [-1, 0]],
        "complex": [[1, 1], [1, 1], [1, 1], [1, 1]],
        "repeated": [[-2, 0], [2, 0], [1, 1]],
        "full": [[2, 2], [2, 1], [1, 2]],
        "mixed": [[-1, 0], [1, 1], [2, 2], [-1, 0]],
        LARGE: [[-3, 0], [-3, 0], [-3, 0], [3, 3], [3, 9]],
    }[cls]
    omega = np.logspace(-1, 2, n_omega)
    return fixed, damped_stack(shape_of(fixed), omega, seed + (*CLASSES, LARGE).index(cls))


def ab13md_structure(blocks: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """AB13MD's nblock, itype for the nearest structure it accepts (see the module docstring),
    in the square layout of ``BlockStructure.pad``."""
    nblock, itype = [], []
    for r, c in blocks:
        if c == 0:
            nblock += [1] * abs(r)
            itype += [1 if r < 0 else 2] * abs(r)
        else:
            nblock.append(max(r, c))
            itype.append(2)
    return np.array(nblock), np.array(itype)


def ab13md_bound(M: np.ndarray, blocks: list[list[int]]) -> tuple[float, bool]:
    """AB13MD's upper bound for one matrix (n_out, n_in) and whether its own certificate holds
    (its D, G make the LMI negative semidefinite to 1e-8 relative); (nan, False) when AB13MD
    fails."""
    from slycot import ab13md

    s = block_structure(blocks, M.shape)
    Z = s.pad(np.asarray(M, dtype=complex))
    nblock, itype = ab13md_structure(blocks)
    if Z.shape == (1, 1) and itype[0] == 1:
        z = Z[0, 0]
        return (abs(z) if z.imag == 0 else 0.0), True
    try:
        bound, d, g, _ = ab13md(Z, nblock, itype)
    except Exception:  # slycot raises its own error classes on AB13MD's info codes
        return float("nan"), False
    return float(bound), _ab13md_certified(Z, bound, d, g)


def ab13md_loop(stack: np.ndarray, blocks: list[list[int]]) -> tuple[np.ndarray, float]:
    """AB13MD's upper bound at every matrix of ``stack`` (S, n_out, n_in), one cold call each,
    and the CPU seconds (time.process_time, BLAS at one thread as mu runs it) of those calls
    alone: the structure is prepared and the stack padded once beforehand, as a user's loop
    would, and no certificate is checked (nan where AB13MD fails). The competitor's time in the
    stack benchmarks."""
    import time

    from slycot import ab13md

    s = block_structure(blocks, stack.shape[1:])
    Z = s.pad(np.asarray(stack, dtype=complex))
    nblock, itype = ab13md_structure(blocks)
    if Z.shape[1:] == (1, 1) and itype[0] == 1:
        return np.where(Z[:, 0, 0].imag == 0, np.abs(Z[:, 0, 0]), 0.0), 0.0
    out = np.full(len(Z), np.nan)
    # BLAS at one thread, as mu runs it: at N = 21 AB13MD's CPU time with two OpenBLAS threads
    # is twice its wall time, which is the same either way (30 rows of the large class stack:
    # 5.7-6.0 s CPU, 2.9-3.0 s wall; one thread 3.0 s and 2.9-3.0 s); no change below N ~ 10
    with threadpool_limits(1):
        t0 = time.process_time()
        for k, z in enumerate(Z):
            try:
                out[k] = ab13md(z, nblock, itype)[0]
            except Exception:  # slycot raises its own error classes on AB13MD's info codes
                pass
        elapsed = time.process_time() - t0
    return out, elapsed


def _ab13md_certified(Z: np.ndarray, bound: float, d: np.ndarray, g: np.ndarray) -> bool:
    D2 = np.diag(np.asarray(d, float) ** 2)
    G = np.diag(np.asarray(g, float))
    ZH = np.conj(Z.T)
    lmi = ZH @ D2 @ Z + 1j * (G @ Z - ZH @ G) - bound**2 * D2
    top = np.linalg.eigvalsh(0.5 * (lmi + np.conj(lmi.T)))[-1]
    size = np.linalg.norm(ZH @ D2 @ Z) + 2 * np.linalg.norm(G @ Z) + bound**2 * np.linalg.norm(D2)
    return bool(np.isfinite(top) and top <= 1e-8 * size)


@dataclass(frozen=True)
class Comparison:
    """flexsat against AB13MD on the cases of a class.

    Attributes
    ----------
    upper, lower, reference : ndarray, shape (n,)
        flexsat's bounds and AB13MD's bound (nan where AB13MD failed or no flexsat result).
    reference_certified : ndarray of bool, shape (n,)
        AB13MD's own D, G prove its bound.
    bad : ndarray of bool, shape (n,)
        A result that must not happen: an exception, a non-finite bound, or lower > upper.
    zero : ndarray of bool, shape (n,)
        An upper bound of 0 where AB13MD's is above the working precision: legitimate only
        because the bound returned is certified by its D, G (mu = 0 happens, e.g. a real
        repeated scalar and no real eigenvalue), reported apart.
    blocks, kinds : list
        Each case's structure and matrix kind.
    matrices : list of ndarray
        Each case's matrix.
    flexsat_s, ab13md_s : float
        Time spent in each.
    """

    upper: np.ndarray
    lower: np.ndarray
    reference: np.ndarray
    reference_certified: np.ndarray
    bad: np.ndarray
    zero: np.ndarray
    blocks: list
    kinds: list
    matrices: list
    flexsat_s: float
    ab13md_s: float

    @property
    def rel_above(self) -> np.ndarray:
        """(upper - reference) / reference; 0 where the reference is missing or where flexsat's
        bound is below ``FLOOR`` ||M||_F (both zero at working precision: an LMI t D - A >= 0
        cannot be checked in double precision for t below about 1e-15 ||M||^2, and AB13MD's
        own bound is then below what it can certify too)."""
        size = np.array([np.linalg.norm(m) for m in self.matrices])
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = (self.upper - self.reference) / self.reference
        usable = np.isfinite(rel) & (self.reference > 0) & (self.upper > FLOOR * size)
        return np.where(usable, rel, 0.0)


def compare(cls: str, count: int, seed: int = 0, **mu_options: object) -> Comparison:
    """Run flexsat's ``mu`` (stack by stack) and AB13MD (matrix by matrix) on ``count`` cases."""
    import time

    from flexsat.robust import mu

    upper, lower, ref, certified, bad, zero, blocks, kinds, mats = ([] for _ in range(9))
    t_flexsat = t_ab13md = 0.0
    for case in cases(cls, count, seed):
        t0 = time.perf_counter()
        try:
            b = mu(case.matrices, case.blocks, **mu_options)
            up, lo = b.upper, b.lower
            broke = ~np.isfinite(up) | ~np.isfinite(lo) | (lo > up) | (up < 0)
        except Exception:  # counted as a bad result, the class report says how many
            up = lo = np.full(len(case.matrices), np.nan)
            broke = np.ones(len(case.matrices), dtype=bool)
        t_flexsat += time.perf_counter() - t0
        t0 = time.perf_counter()
        refs = [ab13md_bound(m, case.blocks) for m in case.matrices]
        t_ab13md += time.perf_counter() - t0
        r = np.array([x[0] for x in refs])
        size = np.linalg.norm(case.matrices, axis=(1, 2))
        zero += list((up == 0) & (r > FLOOR * size))
        upper += list(up)
        lower += list(lo)
        ref += list(r)
        certified += [x[1] for x in refs]
        bad += list(broke)
        blocks += [case.blocks] * len(case.matrices)
        kinds += list(case.kinds)
        mats += list(case.matrices)
    return Comparison(
        np.array(upper),
        np.array(lower),
        np.array(ref),
        np.array(certified),
        np.array(bad),
        np.array(zero),
        blocks,
        kinds,
        mats,
        t_flexsat,
        t_ab13md,
    )


def real_scalar_reference(M: np.ndarray, radius: float, points: int = 200_001) -> float:
    """mu of k = 2 or 3 real scalars by brute force, independent of ``flexsat.robust.realmu``:
    the smallest ||delta||_inf over real zeros of det(I - M diag(delta)) found in
    [-radius, radius]^k, as 1 / that norm (0 when none is found).

    Each zero found is exact (f is affine in each coordinate, which is solved for), so the value
    is never above mu; it is below mu by the grid's resolution (2 radius / points relative to
    the minimiser's norm, about). Complex M, k = 3: a grid of ``points`` values of one
    coordinate t (each coordinate in turn), and at each t the zero set's points in the other
    two, f = a + b x + c y + d x y with y = -(a + b x) / (c + d x) real where
    Im((a + b x) conj(c + d x)) = 0, a quadratic (or linear) equation in x. Complex M, k = 2:
    the sign changes of Im(a conj(b)) of f = a + b x over a grid of t, bisected to rounding.
    Real M: a grid of all coordinates but one (``points`` ** (k - 1) values: keep ``points``
    near 2,000 for k = 3), that one solved. The coefficients a, b, ... come from determinants
    evaluated at the grid points; for k = 2 from M's entries and det M, and Im(a conj(b))'s
    coefficients in t in rational arithmetic (a nilpotent M's det M is at the rounding level of
    its entries' products, and so is the cancellation in Im(a conj(b)); each is rounded once).
    """
    k = M.shape[0]
    M = np.asarray(M, dtype=complex)

    def det(D: np.ndarray) -> np.ndarray:
        return np.linalg.det(np.eye(k) - M[None] * D[:, None, :])

    grid = np.linspace(-radius, radius, points)
    best = np.inf
    real = bool(np.all(M.imag == 0))
    if real or k == 2:
        determinant = _exact_det2(M) if k == 2 else 0j
        for solved in range(k):
            others = [i for i in range(k) if i != solved]
            G = np.stack(np.meshgrid(*([grid] * (k - 1)), indexing="ij"), axis=-1)
            G = G.reshape(-1, k - 1)

            def affine(values: np.ndarray, others=others, solved=solved):
                if k == 2:
                    # f = (1 - m_oo t) + x (-m_ss + det(M) t), det M exact (rounded once)
                    o, t = others[0], values[:, 0]
                    return 1 - M[o, o] * t, -M[solved, solved] + determinant * t
                D = np.zeros((len(values), k))
                D[:, others] = values
                A = det(D)
                D[:, solved] = radius
                return A, (det(D) - A) / radius

            # for k = 2, Im(A conj(B))'s coefficients in t (rational arithmetic, once)
            h = _pair_imaginary_coefficients(M, solved) if k == 2 and not real else None

            def imaginary(values: np.ndarray, A: np.ndarray, B: np.ndarray, h=h):
                """Im(A conj(B)), whose zeros give real x = -A / B; for k = 2 from its
                coefficients ``h`` in t: det M and Im(m_oo conj(m_ss)) cancel at the rounding
                level of the entries for a nilpotent M, where the product of the rounded A and
                B is noise."""
                if h is None:
                    return np.imag(A * np.conj(B))
                t = values[:, 0]
                return (h[2] * t + h[1]) * t + h[0]

            A, B = affine(G)
            if real:
                with np.errstate(all="ignore"):
                    x = -A.real / B.real
                pts = np.zeros((len(G), k))
                pts[:, others], pts[:, solved] = G, x
            else:
                h = imaginary(G, A, B)
                change = np.flatnonzero(np.sign(h[:-1]) != np.sign(h[1:]))
                lo, hi, h_lo = G[change, 0].copy(), G[change + 1, 0].copy(), h[change]
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    Am, Bm = affine(mid[:, None])
                    h_mid = imaginary(mid[:, None], Am, Bm)
                    same = np.sign(h_mid) == np.sign(h_lo)
                    lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
                    h_lo = np.where(same, h_mid, h_lo)
                Am, Bm = affine(lo[:, None])
                pts = np.zeros((len(lo), k))
                with np.errstate(all="ignore"):
                    pts[:, others[0]], pts[:, solved] = lo, np.real(-Am / Bm)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts):
                best = min(best, float(np.max(np.abs(pts), axis=1).min()))
    else:
        for i in range(k):
            j, l = (m for m in range(k) if m != i)
            D = np.zeros((points, k))
            D[:, i] = grid
            # differences at offsets of the grid's own size (unit offsets cancel at large t)
            a = det(D)
            D[:, j] = radius
            ab = det(D)
            D[:, l] = radius
            abcd = det(D)
            D[:, j] = 0.0
            ac = det(D)
            b, c = (ab - a) / radius, (ac - a) / radius
            d = (abcd - ab - ac + a) / radius**2
            alpha = np.imag(b * np.conj(d))
            beta = np.imag(a * np.conj(d) + b * np.conj(c))
            gamma = np.imag(a * np.conj(c))
            disc = beta**2 - 4 * alpha * gamma
            linear = np.abs(alpha) <= 1e-9 * (np.abs(beta) + np.abs(gamma))
            usable = (disc >= 0) | linear
            s = np.sqrt(np.where(disc >= 0, disc, 0.0))
            with np.errstate(all="ignore"):
                q = -0.5 * (beta + np.where(beta >= 0, s, -s))
                for x in (np.where(linear, -gamma / beta, q / alpha), gamma / q):
                    y = -(a + b * x) / (c + d * x)
                    norm = np.maximum(np.maximum(np.abs(grid), np.abs(x)), np.abs(y.real))
                    exact = np.abs(y.imag) <= 1e-11 * np.maximum(np.abs(y), radius)
                    norm = np.where(usable & exact & np.isfinite(norm), norm, np.inf)
                    best = min(best, float(norm.min()))
    return 0.0 if not np.isfinite(best) else 1.0 / best


def _exact_entries(M: np.ndarray) -> list[list[tuple[Fraction, Fraction]]]:
    return [[(Fraction(float(v.real)), Fraction(float(v.imag))) for v in row] for row in M]


def _exact_det2_parts(M: np.ndarray) -> tuple[Fraction, Fraction]:
    """det M of a 2 x 2 M in rational arithmetic: (real part, imaginary part)."""
    (p, q), (r, t) = _exact_entries(M)
    re = p[0] * t[0] - p[1] * t[1] - (q[0] * r[0] - q[1] * r[1])
    im = p[0] * t[1] + p[1] * t[0] - (q[0] * r[1] + q[1] * r[0])
    return re, im


def _exact_det2(M: np.ndarray) -> complex:
    """det M of a 2 x 2 M in rational arithmetic, rounded once."""
    re, im = _exact_det2_parts(M)
    return complex(float(re), float(im))


def _pair_imaginary_coefficients(M: np.ndarray, solved: int) -> tuple[float, float, float]:
    """h0, h1, h2 of Im(A conj(B)) = h0 + h1 t + h2 t^2 for A = 1 - m_oo t, B = -m_ss + c t
    (c = det M, o the other index), each computed in rational arithmetic and rounded once."""
    (p, _), (_, t) = _exact_entries(M)
    c_re, c_im = _exact_det2_parts(M)
    ss, oo = (p, t) if solved == 0 else (t, p)
    # A conj(B) = (1 - oo t)(-conj(ss) + conj(c) t)
    h0 = ss[1]
    h1 = -c_im + (oo[1] * ss[0] - oo[0] * ss[1])
    h2 = -(oo[1] * c_re - oo[0] * c_im)
    return float(h0), float(h1), float(h2)


def random_delta(s, rng: np.random.Generator, size: float = 1.0) -> np.ndarray:
    """A random Delta of block structure ``s`` (a BlockStructure) in its square layout
    (N x N): full blocks complex Gaussian, scalar blocks a real or complex Gaussian times I,
    every entry of about ``size``."""
    delta = np.zeros((s.size, s.size), complex)
    for blk in s.blocks:
        if blk.kind == "full":
            shape = (blk.size, blk.size)
            part = rng.normal(size=shape) + 1j * rng.normal(size=shape)
        else:
            value = rng.normal() + (1j * rng.normal() if blk.kind == "complex" else 0.0)
            part = value * np.eye(blk.size)
        delta[blk.slots, blk.slots] = size * part
    return delta


def never_singular(M: np.ndarray, s, rng: np.random.Generator, draws: int = 10) -> bool:
    """Whether det(I - M Delta) = 1 (to 1e-6) on ``draws`` random Delta of structure ``s`` of
    entries about 1e3 / max|M|: what mu = 0 from a zero pattern with no cycle means (a
    zero of det(I - M Delta) would need ||Delta|| ~ 1 / mu)."""
    Mp = s.pad(np.asarray(M, dtype=complex))
    Mu = Mp / np.max(np.abs(Mp))
    eye = np.eye(s.size)
    return all(
        abs(np.linalg.det(eye - Mu @ random_delta(s, rng, 1e3)) - 1) < 1e-6 for _ in range(draws)
    )
