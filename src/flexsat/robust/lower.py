"""Lower bound on mu: the power iteration of Packard and Doyle (complex blocks) and Young and
Doyle (mixed), whose fixed points are the stationarity conditions of max rho_R(Q M) over unit
perturbations Q.

The bound returned is not the iteration's estimate but the exact value of a perturbation built
from it: Delta with det(I - M Delta) = 0, lower = 1 / sigma_max(Delta). General code: it knows
block structures (:mod:`flexsat.robust.blocks`), nothing of where M comes from.

With real blocks the iteration often stops far below mu (a purely real structure, or real
parameters that nearly close the loop alone, as on a lightly damped mode). :func:`ascend`
then descends the size of an exact perturbation over its real parameters, the complex part
closing the loop exactly at every step (for mixed structures), or raises the real eigenvalue
of Q M along the set where it stays real (for purely real ones).
"""

from __future__ import annotations

import numpy as np

from flexsat.robust.blocks import BlockStructure
from flexsat.robust.scalings import vector_norm

__all__ = ["ascend", "exact_lower_bound", "lower_bound"]

_TINY = 1e-300
# the local descent starts from every vertex of the real parameters' box up to this many
_ALL_VERTICES = 4
# purely real structures also start from the midpoints of the box's edges and faces up to this
_ALL_EDGES = 3
# and descends from this many of the best starting points of each matrix
_DESCENTS = 1
# starts of the purely real ascent that climb, per matrix (the best after the first steps)
_REAL_ASCENTS = 3
_REAL_FIRST_STEPS = 6
# alignment sweeps of the block directions per evaluation, for several complex blocks
_ALIGNMENTS = 3
_GENERIC = np.exp(1j * np.arange(1, 65)) / np.sqrt(np.arange(1, 65))
# the room for eigvals' rounding in the spike's test that no peak is below the incumbent
_SPIKE_ROOM = 1e-8
# and in the power iteration's tests that the real or the complex part alone cannot beat the
# best closing
_ALONE_ROOM = 1e-8
# M v for stacks (S, n, n) and (S, n): np.matvec (numpy >= 2.2; the same products to the last
# bit as the matmul, without its reshapes), else the matmul
_matvec = getattr(np, "matvec", None) or (lambda M, v: (M @ v[:, :, None])[:, :, 0])


class _Slots:
    """Per-block sums over slots and per-block values spread back to slots."""

    def __init__(self, structure: BlockStructure) -> None:
        # a product with the membership matrix is much faster than np.add.reduceat on small rows
        self.membership_t = structure.membership().T
        self.owner = np.repeat(np.arange(len(structure.blocks)), [b.size for b in structure.blocks])

    def sum(self, v: np.ndarray) -> np.ndarray:
        """(S, N) -> (S, m)."""
        return v @ self.membership_t

    def spread(self, v: np.ndarray) -> np.ndarray:
        """(S, m) -> (S, N)."""
        return v[:, self.owner]


def lower_bound(
    M: np.ndarray,
    structure: BlockStructure,
    d: np.ndarray,
    restarts: int,
    seed: int = 0,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Power-iteration lower bound, its perturbation, and the block scalings d (S, m) of the
    iteration's fixed point (a starting point for the upper bound), for M (S, N, N).

    The iteration runs from ``restarts`` starting vectors at once (``start`` (S, N) when given,
    else the leading right singular vector, then random ones) and the best exact bound is kept.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        Square-layout matrices (:meth:`BlockStructure.pad`).
    structure : BlockStructure
        The block structure (any mix of real, repeated complex and full blocks).
    d : ndarray, shape (S, m)
        Positive scalings of the m blocks (for example Osborne's), one per block: the iteration
        runs on the balanced diag(d) M diag(d)^-1 (d spread over each block's slots), which
        commutes with the structure and so changes the bound nothing, only the convergence.
    restarts : int
        Starting vectors per matrix (>= 1): ``start`` (or the leading right singular vector of
        the balanced matrix), then ``restarts - 1`` random complex ones.
    seed : int, optional
        Seed of the random starting vectors (and of the small perturbation added to all of
        them), so that the bound is reproducible.
    start : ndarray, shape (S, N), optional
        The first starting vector of each matrix, in M's coordinates (for example the top
        eigenvector of an upper bound's pencil); it is balanced by ``d`` here.

    Returns
    -------
    lower : ndarray, shape (S,)
        The best bound 1 / sigma_max(delta), 0 where no start gave an exact perturbation.
    delta : ndarray, complex, shape (S, N, N)
        Its perturbation in the structure, det(I - M delta) = 0 to rounding (zero where none).
    d : ndarray, shape (S, m)
        The block scalings of the iteration's fixed point (sqrt(|w_i| / |a_i|) on complex
        and full blocks, 1 on real ones and where the iteration's vectors vanish) times the
        ``d`` given: a starting point for the upper bound.
    """
    S, N, _ = M.shape
    # Balancing by the (commuting) Osborne scalings speeds the iteration up and changes nothing.
    ds = _Slots(structure).spread(d)
    Mb = ds[:, :, None] * M / ds[:, None, :]
    if start is None:
        start = np.conj(np.linalg.svd(Mb)[2][:, 0, :])
    else:
        start = ds * start
    rng = np.random.default_rng(seed)
    starts = [start]
    starts += [rng.normal(size=(S, N)) + 1j * rng.normal(size=(S, N)) for _ in range(restarts - 1)]
    b0 = np.concatenate(starts) + 0.01 * (rng.random((restarts * S, N)) - 0.5)
    lower, delta, d_fixed = _power_iteration(np.tile(Mb, (restarts, 1, 1)), structure, b0)
    pick = lower.reshape(restarts, S).argmax(axis=0) * S + np.arange(S)
    lower, delta = lower[pick], delta[pick]
    # a bound stands only on an exact perturbation: I - M Delta singular to rounding
    exact = _singular(M, delta, lower > 0)
    lower = np.where(exact, lower, 0.0)
    delta = np.where(exact[:, None, None], delta, 0.0)
    return lower, delta, d_fixed[pick] * d


def _power_iteration(
    Mb: np.ndarray, structure: BlockStructure, b: np.ndarray, iterations: int = 80
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Young-Doyle power iteration from b (S, N); exact bound, perturbation, fixed-point d."""
    S, N, _ = Mb.shape
    slots = _Slots(structure)
    kinds = np.array([b.kind for b in structure.blocks])
    is_real = kinds == "real"
    slot_real = is_real[slots.owner]
    a, b, w, qb = _iterate(Mb, structure, slots, b, iterations)
    eps = 100 * np.finfo(float).eps

    def norms(v: np.ndarray) -> np.ndarray:
        return np.sqrt(slots.sum(np.abs(v) ** 2))

    # The unit perturbation Q of the iteration: b = Q a block by block.
    Q = np.zeros((S, N, N), complex)
    na = norms(a)
    for i, blk in enumerate(structure.blocks):
        sl = blk.slots
        if blk.kind == "real":
            Q[:, sl, sl] = qb[:, i, None, None] * np.eye(blk.size)
        elif blk.kind == "complex":
            aw = (np.conj(a[:, sl]) * w[:, sl]).sum(axis=1)
            ph = np.where(np.abs(aw) > eps, aw / np.maximum(np.abs(aw), eps), 1.0)
            Q[:, sl, sl] = ph[:, None, None] * np.eye(blk.size)
        else:
            outer = b[:, sl, None] * np.conj(a[:, None, sl])
            nrm = np.maximum(na[:, i] ** 2, _TINY)
            Q[:, sl, sl] = np.where((na[:, i] > eps)[:, None, None], outer / nrm[:, None, None], 0)
    # At a fixed point z = D a with D = diag(|w_i| / |a_i|) (Packard and Doyle), a scaling that
    # certifies the bound when it is mu; in M's coordinates it is multiplied by the balancing.
    nw = norms(w)
    ok = (na > eps) & (nw > eps) & ~is_real
    d_fixed = np.sqrt(np.where(ok, nw / np.where(ok, na, 1.0), 1.0))
    # Delta commutes with the balancing diag(ds), so a perturbation of Mb is one of M.
    if not structure.has_real:
        return (*_close_complex(Mb, Q, structure), d_fixed)
    beta = np.linalg.norm(np.einsum("sij,sj->si", Mb, b), axis=1)
    real_owner = np.cumsum(is_real)[slots.owner[slot_real]] - 1
    return (*_close_mixed(Mb, Q, structure, slot_real, real_owner, beta), d_fixed)


def _iterate(
    Mb: np.ndarray, structure: BlockStructure, slots: _Slots, b: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The iteration's vectors a, b, w (S, N) and real-block values qb (S, m) after
    ``iterations`` steps from b, each row leaving once its b moves by less than 1e-9 (tested
    every 10 steps); ``slots``: the structure's (:class:`_Slots`, its caller's)."""
    S, N, _ = Mb.shape
    kinds = np.array([b.kind for b in structure.blocks])
    is_real = kinds == "real"
    is_rep = kinds == "complex"
    is_full = kinds == "full"
    MbH = np.conj(np.swapaxes(Mb, -1, -2))
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    w = b.copy()
    qb = np.ones((S, len(kinds)))
    step = N / 4.0
    eps = 100 * np.finfo(float).eps
    a_out, b_out, w_out = (np.zeros_like(b) for _ in range(3))
    qb_out = np.zeros_like(qb)
    rows, Mrun, MrunH = np.arange(S), Mb, MbH
    # the kinds present: the terms of the others are zero and not formed (each is several
    # small numpy calls per iteration, the iteration's cost on the few rows of a late call)
    has_real, has_rep, has_full = bool(is_real.any()), bool(is_rep.any()), bool(is_full.any())
    # z and b are block by block a multiple of w and a (repeated and real blocks) or of a and w
    # (full blocks): one coefficient per block and one product (the other vector's terms are
    # zero), the same to the last bit as the sum of both terms
    slot_full = is_full[slots.owner]
    all_real = bool(is_real.all())
    # The loop does the same operations on the same operands as written plainly (unit(v) =
    # v / max(||v||, tiny), per-block sums by the membership product), to the last bit, in
    # fewer or cheaper numpy calls (on the few rows of a late call each costs its overhead,
    # not its arithmetic): constants as 0-d arrays (a Python float is converted per call),
    # _matvec, ``dot`` for the membership products (half matmul's overhead), the membership
    # as complex for the complex sums (numpy's cast per call, C-contiguous as the cast's: in
    # the transposed layout a single row's sums round differently), conj(w) once for the two sums
    # that use it, the spread to slots by ``take`` (a third of fancy indexing's overhead),
    # the guard of na_safe formed only where it acts (na + 0.0 is na), where(c, x, 0) as x * c
    # (x finite: x * 1.0 is x). (The rows that leave are still taken by boolean indexing,
    # which keeps MrunH's transposed layout: ``take`` copies it C-contiguous, and the products
    # with it would round differently.)
    mt, owner = slots.membership_t, slots.owner
    mtc = mt.astype(complex, order="C")
    eps0, tiny0, step0 = np.array(eps), np.array(_TINY), np.array(step)
    lo, hi = np.array(-1.0), np.array(1.0)
    nw = np.sqrt(np.square(np.abs(w)).dot(mt))
    cw = np.conj(w)
    for it in range(iterations):
        b_before = b
        v = _matvec(Mrun, b)
        a = v / np.maximum(
            np.sqrt(np.add.reduce((v.conj() * v).real, axis=1, keepdims=True)), tiny0
        )
        if it == 0:
            qb = ((np.conj(b) * a).dot(mtc)).real
        # (nw: w's, from the iteration before)
        na = np.sqrt(np.square(np.abs(a)).dot(mt))
        nb = np.sqrt(np.square(np.abs(b)).dot(mt))
        wa = (cw * a).dot(mtc)
        on_w = 0.0
        if has_full:
            # (on a, the full blocks' only; the others' are replaced below)
            on_w = nw / np.maximum(na, tiny0) * (na > eps0 * nw)
        if has_rep:
            size = np.abs(wa)
            on_w = np.where(is_rep, wa / np.maximum(size, eps0) * (size > eps0), on_w)
        if has_real:
            small = na <= eps0 * nb
            na_safe = na + small * (nb + eps0) if small.any() else na
            # (sign * (nb / na_safe) is (sign * nb) / na_safe exactly: sign is -1, 0 or 1)
            gain = nb / na_safe
            # (x / max(|x|, 1) is x clipped to [-1, 1] exactly)
            qz = np.minimum(np.maximum(np.sign(qb) * gain + step0 * wa.real, lo), hi)
            on_w = qz if all_real else np.where(is_real, qz, on_w)
        z = on_w.take(owner, axis=1) * (np.where(slot_full, a, w) if has_full else w)
        v = _matvec(MrunH, z)
        w = v / np.maximum(
            np.sqrt(np.add.reduce((v.conj() * v).real, axis=1, keepdims=True)), tiny0
        )
        nw = np.sqrt(np.square(np.abs(w)).dot(mt))
        cw = np.conj(w)
        wa = (cw * a).dot(mtc)
        on_a = 0.0
        if has_full:
            on_a = na / np.maximum(nw, tiny0) * (nw > eps0 * na)
        if has_rep:
            size = np.abs(wa)
            on_a = np.where(is_rep, np.conj(wa) / np.maximum(size, eps0) * (size > eps0), on_a)
        if has_real:
            qb = np.minimum(np.maximum(np.sign(qz) * gain + step0 * wa.real, lo), hi)
            on_a = qb if all_real else np.where(is_real, qb, on_a)
        b = on_a.take(owner, axis=1) * (np.where(slot_full, w, a) if has_full else a)
        if it % 10 == 9:
            # converged rows leave the iteration; the rest is compressed
            moving = np.abs(b - b_before).max(axis=1) >= 1e-9
            still = ~moving
            for full, part in ((a_out, a), (b_out, b), (w_out, w), (qb_out, qb)):
                full[rows[still]] = part[still]
            rows, a, b, w, qb = rows[moving], a[moving], b[moving], w[moving], qb[moving]
            Mrun, MrunH, nw, cw = Mrun[moving], MrunH[moving], nw[moving], cw[moving]
            if rows.size == 0:
                break
    for full, part in ((a_out, a), (b_out, b), (w_out, w), (qb_out, qb)):
        full[rows] = part
    return a_out, b_out, w_out, qb_out


def _close_complex(
    M: np.ndarray, Q: np.ndarray, structure: BlockStructure
) -> tuple[np.ndarray, np.ndarray]:
    """Delta = Q / lambda for the eigenvalue lambda of Q M of largest modulus."""
    ev = np.linalg.eigvals(Q @ M)
    lam = ev[np.arange(len(ev)), np.abs(ev).argmax(axis=1)]
    ok = np.abs(lam) > 1e-14
    delta = np.where(ok[:, None, None], Q / np.where(ok, lam, 1)[:, None, None], 0)
    return _attained(delta, ok, structure), delta


def _attained(delta: np.ndarray, ok: np.ndarray, structure: BlockStructure) -> np.ndarray:
    """The lower bound 1 / sigma_max(Delta) of a singularising Delta in the structure (0 where
    not ok): sigma_max of a block-diagonal Delta is its largest block's, |value| for a scalar
    block (value I), the SVD's only on full blocks (not on the whole N x N Delta)."""
    norms = []
    for blk in structure.blocks:
        sl = blk.slots
        if blk.kind == "full":
            norms.append(np.linalg.norm(delta[:, sl, sl], ord=2, axis=(-2, -1)))
        else:
            norms.append(np.abs(delta[:, blk.start, blk.start]))
    n = np.stack(norms, axis=1).max(axis=1)
    return np.where(ok & (n > 0), 1.0 / np.maximum(n, _TINY), 0.0)


def _close_mixed(
    M: np.ndarray,
    Q: np.ndarray,
    structure: BlockStructure,
    slot_real: np.ndarray,
    real_owner: np.ndarray,
    beta: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The best exact perturbation built from the iteration's Q, for mixed structures.

    Candidates: the real part at Q_r / beta with the complex part closing the loop exactly
    (as the complex eigenvalue of the remaining loop); the complex part alone; the real part
    alone, its eigenvalue made exactly real by Newton steps on the real scalars. ``real_owner``
    numbers the real block (0, 1, ...) of each real slot.
    """
    S, N, _ = M.shape
    r = np.flatnonzero(slot_real)
    c = np.flatnonzero(~slot_real)
    best = np.zeros(S)
    delta = np.zeros((S, N, N), complex)

    def keep(rows: np.ndarray | slice, cand: np.ndarray, full_delta: np.ndarray) -> None:
        """Take the candidates (of ``rows``) that beat the best."""
        take = np.flatnonzero(cand > best[rows])
        at = np.arange(S)[rows][take]
        best[at], delta[at] = cand[take], full_delta[take]

    def may_win(part: np.ndarray) -> np.ndarray:
        """The rows where a candidate whose bound is at most ||part||_F (S, n, n) can beat the
        best (with room for the rounding of eigvals); it is formed there only."""
        with np.errstate(over="ignore", invalid="ignore"):
            return np.flatnonzero(~(vector_norm(part, (1, 2)) * (1 + _ALONE_ROOM) < best))

    if c.size:
        Mrr, Mrc, Mcr, Mcc = (
            M[:, i[:, None], j[None, :]] for i, j in ((r, r), (r, c), (c, r), (c, c))
        )
        Qc = Q[:, c[:, None], c[None, :]]
        safe_beta = np.where(beta > 1e-14, beta, 1.0)
        for alone in (False, True):
            rows: np.ndarray | slice = slice(None)
            if alone:
                # the complex part alone: its bound |lam| / max_k ||Qc_k|| is at most ||Mcc||_F
                # (|lam| <= ||Qc||_2 ||Mcc||_2)
                rows = may_win(Mcc)
                if rows.size == 0:
                    continue
                Dr = 0 * Mrr[rows]
                # Dr = 0: F = I (invertible) and the loop Mcc + 0, not formed (the same values;
                # at most a -0 entry of Mcc becomes +0)
                P = rows.size
                invertible = np.ones(P, dtype=bool)
                loop = Mcc[rows] + 0.0
            else:
                Dr = Q[:, r[:, None], r[None, :]] / safe_beta[:, None, None]
                P = Dr.shape[0]
                F = np.eye(r.size) - Mrr @ Dr
                invertible = np.linalg.svd(F, compute_uv=False)[:, -1] > 1e-10
                F = np.where(invertible[:, None, None], F, np.eye(r.size))
                loop = Mcc + Mcr @ Dr @ np.linalg.solve(F, Mrc)
            ev = np.linalg.eigvals(Qc[rows] @ loop)
            lam = ev[np.arange(P), np.abs(ev).argmax(axis=1)]
            ok = invertible & (np.abs(lam) > 1e-14)
            full_delta = np.zeros((P, N, N), complex)
            full_delta[:, r[:, None], r[None, :]] = Dr
            full_delta[:, c[:, None], c[None, :]] = np.where(
                ok[:, None, None], Qc[rows] / np.where(ok, lam, 1)[:, None, None], 0
            )
            keep(rows, _attained(full_delta, ok, structure), full_delta)
    # one value per real block (the slot of its first row), repeated over its slots
    collect = (real_owner[:, None] == np.arange(real_owner.max() + 1)[None, :]).astype(float)
    first = np.unique(real_owner, return_index=True)[1]
    Mrr = M[:, r[:, None], r[None, :]]
    # its bound lam / max |q_i| is at most rho(Dq Mrr) / max |q_i| <= ||Mrr||_F
    rows = may_win(Mrr)
    if rows.size == 0:
        return best, delta
    lam, q = _real_eigenvalue(Mrr[rows], np.real(Q[rows[:, None], r[first], r[first]]), collect)
    ok = lam > 0
    full_delta = np.zeros((rows.size, N, N), complex)
    full_delta[:, r, r] = np.where(ok[:, None], q[:, real_owner] / np.where(ok, lam, 1)[:, None], 0)
    keep(rows, _attained(full_delta, ok, structure), full_delta)
    return best, delta


def _top_eigenpair(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue of largest modulus of each A (P, n, n), its unit right eigenvector v
    (P, n) and its left one w (P, n), w A = lam w with w . v = 1 (zero where the eigenvalue is
    defective to rounding, as :func:`_left_eigenvector`).

    For n = 3 in closed form (:func:`_top_eigenpair_3`, several times cheaper than ``eig`` on
    the many 3 x 3 matrices of the ascent), ``eig`` on the rows where that is not accurate to
    rounding and for other n."""
    P, n, _ = A.shape
    lam, right, left = np.zeros(P, complex), np.zeros((P, n), complex), np.zeros((P, n), complex)
    rows = np.arange(P)
    if n == 3 and P:
        lam, right, left, ok = _top_eigenpair_3(A)
        rows = np.flatnonzero(~ok)
    if rows.size:
        ev, V = np.linalg.eig(A[rows])
        k = np.abs(ev).argmax(axis=1)
        idx = np.arange(rows.size)
        lam[rows], right[rows], left[rows] = ev[idx, k], V[idx, :, k], _left_eigenvector(V, k)
    return lam, right, left


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cross products of x, y (..., 3) along the last axis, without conjugation: x . c =
    y . c = 0."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    y0, y1, y2 = y[..., 0], y[..., 1], y[..., 2]
    return np.stack([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0], axis=-1)


# the pairs of rows (columns) whose cross products are the candidate eigenvectors
_FIRST, _SECOND = [0, 0, 1], [1, 2, 2]


_CUBE_ROOTS = np.exp(2j * np.pi / 3 * np.arange(3))


def _top_eigenpair_3(
    A: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_top_eigenpair` of 3 x 3 matrices A (P, 3, 3) in closed form, and where it is
    accurate to rounding (P,).

    The characteristic polynomial's roots by Cardano's formula, each polished by two Newton
    steps on the polynomial; the right (left) eigenvector of the root of largest modulus is the
    largest cross product of two rows (columns) of A - lam I. Accepted where the top modulus is
    separated from the next (relative 1e-9, so the choice is ``eig``'s), the top eigenvalue from
    the others (relative 1e-3: a well-conditioned eigenvector), both residuals
    ||(A - lam I) v|| and ||w (A - lam I)|| / ||w|| within 1e-13 ||A||_F, and w . v well away
    from 0.
    """
    P = A.shape[0]
    idx = np.arange(P)
    with np.errstate(all="ignore"):
        # on A / ||A||_F: no overflow in the polynomial's coefficients
        norm = np.sqrt((np.abs(A) ** 2).sum(axis=(1, 2)))
        An = A / np.where(norm > 0, norm, 1.0)[:, None, None]
        d0, d1, d2 = An[:, 0, 0], An[:, 1, 1], An[:, 2, 2]
        a01, a10, a02 = An[:, 0, 1], An[:, 1, 0], An[:, 0, 2]
        a20, a12, a21 = An[:, 2, 0], An[:, 1, 2], An[:, 2, 1]
        # lam^3 - tr lam^2 + minors lam - det = 0; lam = t + tr / 3, t^3 + p t + q = 0
        tr = d0 + d1 + d2
        m12 = d1 * d2 - a12 * a21
        minors = d0 * d1 - a01 * a10 + d0 * d2 - a02 * a20 + m12
        det = d0 * m12 - a01 * (a10 * d2 - a12 * a20) + a02 * (a10 * a21 - d1 * a20)
        mean = tr / 3
        p = minors - tr * mean
        q = minors * mean - det - 2 * mean**3
        disc = np.sqrt(0.25 * q * q + p**3 / 27)
        # the larger of -q/2 +- disc (no cancellation)
        plus, minus = -0.5 * q + disc, -0.5 * q - disc
        u = np.where(np.abs(plus) >= np.abs(minus), plus, minus)
        C = (u ** (1 / 3))[:, None] * _CUBE_ROOTS
        lam = C - (p / 3)[:, None] / C + mean[:, None]
        for _ in range(2):
            f = ((lam - tr[:, None]) * lam + minors[:, None]) * lam - det[:, None]
            df = (3 * lam - 2 * tr[:, None]) * lam + minors[:, None]
            lam = lam - f / df
        size = np.abs(lam)
        k = np.where(np.isfinite(size), size, -1.0).argmax(axis=1)
        top = lam[idx, k]
        others = np.arange(3) != k[:, None]
        second = np.where(others, size, -np.inf).max(axis=1)
        sep = np.where(others, np.abs(lam - top[:, None]), np.inf).min(axis=1)
        B = An - top[:, None, None] * np.eye(3)
        # the three cross products of pairs of rows (columns) at once, (P, 3, 3): the largest
        Bt = np.swapaxes(B, 1, 2)
        rows = _cross(B[:, _FIRST], B[:, _SECOND])
        cols = _cross(Bt[:, _FIRST], Bt[:, _SECOND])
        v, w = (c[idx, (np.abs(c) ** 2).sum(axis=2).argmax(axis=1)] for c in (rows, cols))
        v = v / np.sqrt((np.abs(v) ** 2).sum(axis=1))[:, None]
        wv = (w * v).sum(axis=1)
        cos = np.abs(wv) / np.sqrt((np.abs(w) ** 2).sum(axis=1))
        w = w / wv[:, None]
        res_v = (np.abs(np.einsum("sij,sj->si", B, v)) ** 2).sum(axis=1)
        res_w = (np.abs(np.einsum("si,sij->sj", w, B)) ** 2).sum(axis=1)
        res_w = res_w / (np.abs(w) ** 2).sum(axis=1)
        ok = (second < (1 - 1e-9) * np.abs(top)) & (sep > 1e-3 * np.abs(top))
        ok &= (res_v <= 1e-26) & (res_w <= 1e-26) & (cos > 1e-3) & (norm > 0)
        ok &= np.isfinite(top) & np.isfinite(v).all(axis=1) & np.isfinite(w).all(axis=1)
        top = top * norm
    return top, v, w, ok


def _left_eigenvector(V: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Row k (S,) of V^-1 for eigenvector matrices V (S, n, n): the left eigenvector w with
    w A = lam w and w . v = 1 for the right one v = V[:, :, k] (S, n). Zero where V is singular
    to rounding (a defective eigenvalue has no derivative): those rows make no step."""
    idx = np.arange(V.shape[0])
    with np.errstate(all="ignore"):
        try:
            W = np.linalg.inv(V)
        except np.linalg.LinAlgError:  # an exactly defective matrix in the stack
            W = np.linalg.pinv(V)
        left = W[idx, k, :]
        unit = np.einsum("si,si->s", left, V[idx, :, k])
    ok = np.isfinite(left).all(axis=1) & (np.abs(unit - 1) <= 1e-6)
    return np.where(ok[:, None], left, 0.0)


def _real_candidate(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue of each A (S, n, n) closest to the real axis among the large ones (the
    largest |lam| - 10 |Im lam|), its right eigenvector v (S, n) and its left one w (S, n),
    w A = lam w with w . v = 1 (zero where defective to rounding, as :func:`_left_eigenvector`).

    For n = 2 in closed form (:func:`_eigen_2`, several times cheaper than ``eig`` on the many
    2 x 2 matrices of two real scalars), ``eig`` on the rows where that is not accurate to
    rounding and for other n."""
    S, n, _ = A.shape
    lam, right, left = np.zeros(S, complex), np.zeros((S, n), complex), np.zeros((S, n), complex)
    rows = np.arange(S)
    if n == 2 and S:
        ev, V, W, ok = _eigen_2(A)
        # (scores tied to rounding, a complex pair: the first, as eig's order has it)
        score = np.abs(ev) - 10 * np.abs(ev.imag)
        k = (score[:, 1] > score[:, 0] + 1e-13 * np.abs(ev).max(axis=1)).astype(int)
        idx = np.arange(S)
        lam, right, left = ev[idx, k], V[idx, :, k], W[idx, k, :]
        rows = np.flatnonzero(~ok)
    if rows.size:
        ev, V = np.linalg.eig(A[rows])
        k = (np.abs(ev) - 10 * np.abs(ev.imag)).argmax(axis=1)
        idx = np.arange(rows.size)
        lam[rows], right[rows], left[rows] = ev[idx, k], V[idx, :, k], _left_eigenvector(V, k)
    return lam, right, left


def _eigen_2(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (S, 2), unit right eigenvectors (columns of V, (S, 2, 2)) and left ones
    (rows of W = V^-1, (S, 2, 2)) of 2 x 2 matrices A (S, 2, 2) in closed form, and where they
    are accurate to rounding (S,).

    lam = (a + d) / 2 +- sqrt(((a - d) / 2)^2 + b c), in ``eig``'s order for a real matrix with
    a complex pair (positive imaginary part first); the smaller root is det / the larger one
    (no cancellation). The right eigenvector of lam is the larger of (b, lam - a) and
    (lam - d, c), the left one the larger of (c, lam - a) and (lam - d, b), scaled so that
    w . v = 1. Accepted where the eigenvalues are separated (relative 1e-6: well-conditioned
    eigenvectors), both residuals within 1e-13 ||A||_F and w . v well away from 0.
    """
    S = A.shape[0]
    with np.errstate(all="ignore"):
        norm = np.sqrt((np.abs(A) ** 2).sum(axis=(1, 2)))
        An = A / np.where(norm > 0, norm, 1.0)[:, None, None]
        a, b, c, d = An[:, 0, 0], An[:, 0, 1], An[:, 1, 0], An[:, 1, 1]
        mean = 0.5 * (a + d)
        disc = np.sqrt((0.5 * (a - d)) ** 2 + b * c)
        plus, minus = mean + disc, mean - disc
        det = a * d - b * c
        # (a tie, a real matrix's complex pair: the root of positive imaginary part first)
        first = (np.abs(plus) > np.abs(minus)) | (
            (np.abs(plus) == np.abs(minus)) & (plus.imag >= minus.imag)
        )
        big = np.where(first, plus, minus)
        small = np.where(np.abs(big) > 0, det / np.where(np.abs(big) > 0, big, 1.0), 0.0)
        lam = np.stack([np.where(first, big, small), np.where(first, small, big)], axis=1)
        V = np.empty((S, 2, 2), complex)
        W = np.empty((S, 2, 2), complex)
        ok = (norm > 0) & np.isfinite(lam).all(axis=1)
        ok &= np.abs(lam[:, 0] - lam[:, 1]) > 1e-6 * np.abs(lam).max(axis=1)
        for k in range(2):
            x = lam[:, k]
            r1 = np.stack([b, x - a], axis=1)
            r2 = np.stack([x - d, c], axis=1)
            l1 = np.stack([c, x - a], axis=1)
            l2 = np.stack([x - d, b], axis=1)
            n1, n2 = (np.abs(r1) ** 2).sum(axis=1), (np.abs(r2) ** 2).sum(axis=1)
            v = np.where((n1 >= n2)[:, None], r1, r2)
            v = v / np.sqrt(np.maximum(n1, n2))[:, None]
            m1, m2 = (np.abs(l1) ** 2).sum(axis=1), (np.abs(l2) ** 2).sum(axis=1)
            w = np.where((m1 >= m2)[:, None], l1, l2)
            wv = (w * v).sum(axis=1)
            cos = np.abs(wv) / np.sqrt(np.maximum(m1, m2))
            w = w / wv[:, None]
            B = An - x[:, None, None] * np.eye(2)
            res_v = (np.abs(np.einsum("sij,sj->si", B, v)) ** 2).sum(axis=1)
            res_w = (np.abs(np.einsum("si,sij->sj", w, B)) ** 2).sum(axis=1)
            res_w = res_w / (np.abs(w) ** 2).sum(axis=1)
            ok &= (res_v <= 1e-26) & (res_w <= 1e-26) & (cos > 1e-3)
            ok &= np.isfinite(v).all(axis=1) & np.isfinite(w).all(axis=1)
            V[:, :, k], W[:, k, :] = v, w
        lam = lam * norm[:, None]
    return lam, V, W, ok


def _real_eigenvalue(
    Mrr: np.ndarray, q: np.ndarray, collect: np.ndarray, steps: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """A real eigenvalue of Dq Mrr, made exactly real by Newton steps on q in [-1, 1].

    q (S, m) holds one value per real block, Dq = diag(q spread over the blocks' slots);
    ``collect`` (n_slots, m) is the slot-to-block membership. Returns lam (S,) >= 0 and q with
    Dq Mrr v = lam v (lam = 0 where no real eigenvalue was reached): Delta_r = Dq / lam makes
    I - Mrr Delta_r singular.
    """
    S = Mrr.shape[0]
    q = q.copy()
    lam = np.zeros(S, complex)
    # rows whose eigenvalue is real (or cannot move) leave the iteration
    todo = np.arange(S)
    for _ in range(steps):
        Mt = Mrr[todo]
        lam_t, right, left = _real_candidate((q[todo] @ collect.T)[:, :, None] * Mt)
        lam[todo] = lam_t
        # d lam / d q_i = sum over block i's slots of left_k (Mrr right)_k (left . right = 1)
        g = np.imag(left * np.einsum("sij,sj->si", Mt, right)) @ collect
        gg = (g**2).sum(axis=1)
        real_now = np.abs(lam_t.imag) <= 1e-12 * np.maximum(np.abs(lam_t), _TINY)
        go = ~(real_now | (gg == 0))
        dq = -(lam_t.imag[go] / gg[go])[:, None] * g[go]
        todo = todo[go]
        if todo.size == 0:
            break
        q[todo] = np.clip(q[todo] + dq, -1.0, 1.0)
    # the eigenvalue at the final q (the rows that ran out of steps moved after their last one)
    ev = np.linalg.eigvals((q @ collect.T)[:, :, None] * Mrr)
    lam = ev[np.arange(S), np.abs(ev - lam[:, None]).argmin(axis=1)]
    real_now = np.abs(lam.imag) <= 1e-10 * np.maximum(np.abs(lam), _TINY)
    ok = real_now & (np.abs(lam.real) > 1e-14)
    sign = np.where(lam.real < 0, -1.0, 1.0)
    return np.where(ok, np.abs(lam.real), 0.0), q * sign[:, None]


# ---------------------------------------------------------------------------------------------
# Local descent of the perturbation size over the real parameters


class _Parts:
    """M split into its real (r) and complex (c) slots, and how the complex part is closed.

    The complex part closes exactly when it is one block (a full block at sigma_max, a
    repeated scalar at the spectral radius); several complex blocks close along unit block
    directions, starting from ``Qc`` (S, nc, nc) and aligned at every point (see :func:`_close`).
    """

    _ROWS = ("Mrr", "Mrc", "Mcr", "Mcc", "Qc")

    def __init__(self, M: np.ndarray, structure: BlockStructure, Qc: np.ndarray | None) -> None:
        owner = np.repeat(np.arange(len(structure.blocks)), [b.size for b in structure.blocks])
        real_block = np.array([b.kind == "real" for b in structure.blocks])
        slot_real = real_block[owner]
        self.r, self.c = np.flatnonzero(slot_real), np.flatnonzero(~slot_real)
        # real block index (0 .. m - 1) of every real slot, and the slot-to-block sum
        self.real_owner = np.cumsum(real_block)[owner[self.r]] - 1
        self.m = int(real_block.sum())
        self.collect = (self.real_owner[:, None] == np.arange(self.m)[None, :]).astype(float)
        complex_blocks = [b for b in structure.blocks if b.kind != "real"]
        if len(complex_blocks) == 1:
            self.closing = "full" if complex_blocks[0].kind == "full" else "scalar"
        else:
            self.closing = "directed"
        # each complex block's slots among the complex ones, and whether it is a full block
        starts = np.cumsum([0] + [b.size for b in complex_blocks])
        self.complex_blocks = [
            (slice(a, a + b.size), b.kind == "full")
            for a, b in zip(starts[:-1], complex_blocks, strict=True)
        ]
        r, c = self.r, self.c
        self.Mrr = M[:, r[:, None], r[None, :]]
        self.Mrc = M[:, r[:, None], c[None, :]]
        self.Mcr = M[:, c[:, None], r[None, :]]
        self.Mcc = M[:, c[:, None], c[None, :]]
        self.Qc = Qc

    def take(self, rows: np.ndarray) -> _Parts:
        """The same split for some rows only."""
        part = object.__new__(_Parts)
        part.__dict__.update(self.__dict__)
        for name in self._ROWS:
            value = getattr(self, name)
            setattr(part, name, None if value is None else value[rows])
        return part


class _Point:
    """Points x = s q of the descent, one per row, and the exact perturbation at each.

    For real values x, the rest of the loop Mc(x) = Mcc + Mcr Dr (I - Mrr Dr)^-1 Mrc is closed
    by Dc = unit / gamma with det(I - Mc Dc) = 0 (see :func:`_unit`), so Delta = diag(Dr, Dc)
    is exact and of size max(|x|_inf, 1 / gamma). ``grad`` is d gamma / dx; ``vector`` the
    warm start of the next evaluation nearby (a full block's right singular vector, or the
    block directions of several complex blocks).
    """

    _FIELDS = ("q", "s", "gamma", "grad", "left", "vector", "phase", "size")

    def __init__(self, parts: _Parts, q: np.ndarray, s: np.ndarray, vector: np.ndarray | None):
        self.q, self.s = q, s
        closing = _close(parts, s[:, None] * q, vector)
        self.gamma, self.grad, self.left, self.vector, self.phase = closing
        with np.errstate(divide="ignore", invalid="ignore"):
            size = np.maximum(s * np.abs(q).max(axis=1, initial=0.0), 1.0 / self.gamma)
        self.size = np.where(np.isfinite(size) & (size > 0), size, np.inf)

    def closes(self) -> np.ndarray:
        """Where s gamma(s q) >= 1: the complex part needs no more than s."""
        return self.s * self.gamma >= 1

    def keep(self, other: _Point, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Take ``other``'s rows (for ``rows`` of self) where they are smaller; returns where."""
        better = other.size < self.size[rows] * (1 - 1e-12)
        idx = np.arange(self.size.size)[rows][better]
        for name in self._FIELDS:
            getattr(self, name)[idx] = getattr(other, name)[better]
        return better

    def take(self, rows: np.ndarray) -> _Point:
        """A copy of some rows."""
        point = object.__new__(_Point)
        for name in self._FIELDS:
            setattr(point, name, getattr(self, name)[rows])
        return point


def _close(parts: _Parts, x: np.ndarray, vector: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """The complex closing at real block values x (P, m): gamma (nan where I - Mrr Dr is
    singular), d gamma / dx (P, m), and what :func:`_unit` builds the closing from: the left
    and right vectors (P, nc) and the phase (P,) of the eigenvalue closed."""
    P = x.shape[0]
    nr, nc = parts.r.size, parts.c.size
    dr = x[:, parts.real_owner]
    F = np.eye(nr) - parts.Mrr * dr[:, None, :]
    try:
        Finv = np.linalg.inv(F)
    except np.linalg.LinAlgError:
        # an exactly singular row: the real part alone closes the loop there, at a point the
        # descent cannot use (gamma is infinite); mark it unusable. Row by row, so that a row
        # is singular exactly when LAPACK's LU finds a zero pivot (the smallest singular value
        # of such a row need not be 0: testing that missed rows and raised again).
        Finv = np.empty_like(F)
        for row in range(P):
            try:
                Finv[row] = np.linalg.inv(F[row])
            except np.linalg.LinAlgError:
                Finv[row] = np.nan
    R = Finv @ parts.Mrc  # (I - Mrr Dr)^-1 Mrc
    Mc = parts.Mcc + parts.Mcr @ (dr[:, :, None] * R)
    if parts.closing == "full":
        # Dc = v u^H / |Mc v| with u = Mc v / |Mc v| closes the loop for any unit v; power steps
        # from the last v make |Mc v| the largest singular value
        gram = np.conj(np.swapaxes(Mc, -1, -2)) @ Mc
        # without a last v, more steps from a fixed generic vector
        v = np.broadcast_to(_GENERIC[:nc], (P, nc)) if vector is None else vector
        for _ in range(2 if vector is not None else 8):
            v = np.einsum("sij,sj->si", gram, v)
            v /= np.sqrt((np.abs(v) ** 2).sum(axis=1, keepdims=True)) + _TINY
        Mv = np.einsum("sij,sj->si", Mc, v)
        gamma = np.sqrt((np.abs(Mv) ** 2).sum(axis=1))
        left = Mv / (gamma[:, None] + _TINY)
        right = v
        phase = np.ones(P)
    else:
        if parts.closing == "scalar":
            base = np.broadcast_to(np.eye(nc), Mc.shape)
            sweeps = 1
        else:
            if vector is None:
                # a fresh point: the directions aligned with Mc's top singular pair (the start
                # that matters near a real near-closing, where Mc is nearly rank one)
                U, _, Vh = np.linalg.svd(np.nan_to_num(Mc))
                base = _align(parts, parts.Qc, Vh[:, 0, :], U[:, :, 0], np.ones(P))
            else:
                base = vector.copy()
            sweeps = _ALIGNMENTS
        for sweep in range(sweeps):
            # the left eigenvector w (w right = 1): d lam = w Qc dMc right
            lam, right, w = _top_eigenpair(np.nan_to_num(base @ Mc))
            if sweep == sweeps - 1:
                break
            base = _align(parts, base, w, np.einsum("sij,sj->si", Mc, right), lam)
        left = np.conj(np.einsum("si,sij->sj", w, base))
        gamma = np.abs(lam)
        # d|lam| = Re(conj(phase) d lam)
        phase = np.where(gamma > 0, lam / np.maximum(gamma, _TINY), 1.0)
        v = right if parts.closing == "scalar" else base
    # dMc/dx_i = Mcr (I - Dr Mrr)^-1 E_i (I - Mrr Dr)^-1 Mrc, (I - Dr Mrr)^-1 = I + Dr Finv Mrr
    lM = np.einsum("si,sij->sj", np.conj(left), parts.Mcr)
    lL = lM + np.einsum("si,sij->sj", np.einsum("si,sij->sj", lM * dr, Finv), parts.Mrr)
    b = np.einsum("sij,sj->si", R, right)
    grad = np.real(np.conj(phase)[:, None] * lL * b) @ parts.collect
    bad = ~np.isfinite(gamma + grad.sum(axis=1))
    if bad.any():
        gamma = np.where(bad, np.nan, gamma)
        grad = np.where(bad[:, None], 0.0, grad)
    return gamma, grad, left, v, phase


def _align(
    parts: _Parts, Q: np.ndarray, w: np.ndarray, a: np.ndarray, lam: np.ndarray
) -> np.ndarray:
    """Block directions that raise |lambda| of Q Mc, from its eigenvalue lam with left vector
    w and a = Mc right: each block maximises Re(conj(phase) w_k Q_k a_k) over |Q_k| <= 1 (a
    step of the power iteration on the complex part alone)."""
    c = np.conj(np.where(np.abs(lam) > 0, lam / np.maximum(np.abs(lam), _TINY), 1.0))
    Q = Q.copy()
    for sl, full in parts.complex_blocks:
        wk, ak = w[:, sl], a[:, sl]
        if full:
            scale = vector_norm(wk, 1) * vector_norm(ak, 1)
            block = np.conj(wk)[:, :, None] * np.conj(ak)[:, None, :] * np.conj(c)[:, None, None]
            ok = scale > _TINY
            Q[ok, sl, sl] = block[ok] / scale[ok, None, None]
        else:
            inner = c * (wk * ak).sum(axis=1)
            ok = np.abs(inner) > _TINY
            delta = np.conj(inner[ok]) / np.abs(inner[ok])
            Q[ok, sl, sl] = delta[:, None, None] * np.eye(sl.stop - sl.start)
    return Q


def _unit(parts: _Parts, point: _Point) -> np.ndarray:
    """The unit complex closing Dc * gamma (P, nc, nc): v u^H for a full block (u = Mc v /
    |Mc v|), else Q / phase with Q the block directions (I for one repeated scalar) and phase
    that of the eigenvalue of Q Mc closed."""
    if parts.closing == "full":
        return point.vector[:, :, None] * np.conj(point.left[:, None, :])
    if parts.closing == "scalar":
        return np.eye(parts.c.size)[None] / point.phase[:, None, None]
    return point.vector / point.phase[:, None, None]


def _newton(parts: _Parts, point: _Point, steps: int, limit: float) -> _Point:
    """Newton steps on s gamma(s q) = 1 along the fixed directions, each step within a factor
    ``limit`` of s; returns the smallest exact perturbation met (``point`` included)."""
    best = point.take(np.arange(point.size.size))
    current = point
    for _ in range(steps):
        q, s, gamma = current.q, current.s, current.gamma
        slope = gamma + s * (q * current.grad).sum(axis=1)
        usable = np.isfinite(gamma) & (slope > 1e-3 * gamma)
        s_new = s - (s * gamma - 1) / np.where(usable, slope, 1.0)
        s_new = np.clip(np.where(usable, s_new, s), s / limit, s * limit)
        current = _Point(parts, q, s_new, current.vector)
        best.keep(current)
    return best


def _spike(parts: _Parts, point: _Point) -> _Point:
    """Exact perturbations near the real values that almost close the loop on their own.

    Where I - Mrr Dr(s q) is nearly singular (s = 1 / mu_k for an eigenvalue mu_k of
    Mrr diag(q) close to the positive real axis), gamma(s q) has a narrow peak that Newton's
    method on the smooth part steps over, and a small complex part closes the loop. The peaks
    are visited directly and the left edge of each window where s gamma(s q) >= 1 is found by
    stepping away from the peak, then bisection.
    """
    P = point.size.size
    A = parts.Mrr * point.q[:, parts.real_owner][:, None, :]
    # every |mu_k| is at most ||A||_F: where 1 / ||A||_F is above the incumbent's size (with
    # room for the rounding of eigvals), no peak 1 / Re mu_k is below it, and those rows'
    # eigenvalues are not formed (on the stacks' final polish, 98 % of the rows)
    with np.errstate(over="ignore", invalid="ignore"):
        maybe = np.flatnonzero(~(vector_norm(A, (1, 2)) * point.size * (1 + _SPIKE_ROOM) <= 1))
    mu_k = np.linalg.eigvals(A[maybe]) if maybe.size else np.zeros((0, A.shape[-1]), complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        peaks = np.where(np.real(mu_k) > 0, 1.0 / np.real(mu_k), np.inf)
    rows = np.repeat(maybe, peaks.shape[1])
    peaks = peaks.ravel()
    useful = np.isfinite(peaks) & (peaks < point.size[rows])
    rows, peaks = rows[useful], peaks[useful]
    best = point.take(np.arange(P))
    if rows.size == 0:
        return best
    sub = parts.take(rows)
    q = point.q[rows]
    # the singular vectors change fast near a peak: none is carried over
    found = _Point(sub, q, peaks, None)
    # only the peaks where s gamma(s q) >= 1 hold a window, and only those near the incumbent
    # can lead below it
    inside = np.flatnonzero(found.closes() & (found.size < 1.1 * point.size[rows]))
    if inside.size:
        sub_in, q_in = sub.take(inside), q[inside]
        at = found.take(inside)
        hi, lo = peaks[inside], np.zeros(inside.size)
        for j in (6, 4, 2, 1):
            probe = hi * (1 - 10.0**-j)
            trial = _Point(sub_in, q_in, probe, at.vector)
            at.keep(trial)
            closes = trial.closes()
            still = lo == 0
            hi = np.where(still & closes, probe, hi)
            lo = np.where(still & ~closes, probe, lo)
        for _ in range(10):
            mid = np.where(lo > 0, 0.5 * (lo + hi), hi)
            trial = _Point(sub_in, q_in, mid, at.vector)
            at.keep(trial)
            closes = trial.closes()
            hi = np.where(closes, mid, hi)
            lo = np.where(closes, lo, mid)
        found.keep(at, inside)
    order = np.argsort(found.size, kind="stable")
    first = order[np.unique(rows[order], return_index=True)[1]]
    best.keep(found.take(first), rows[first])
    return best


def _descend(parts: _Parts, point: _Point, iterations: int) -> _Point:
    """Projected gradient steps on the directions q in [-1, 1]^m from ``point``, s following
    by Newton's method; returns the smallest exact perturbation per row."""
    best = point
    tau = np.full(best.size.size, 0.1)
    rows = np.flatnonzero(np.isfinite(best.size))
    for _ in range(iterations):
        if rows.size == 0:
            break
        # s(q) solves s gamma(s q) = 1: ds/dq = -s^2 grad / (gamma + s q . grad)
        q0, s0, g0, dg = best.q[rows], best.s[rows], best.gamma[rows], best.grad[rows]
        slope = g0 + s0 * (q0 * dg).sum(axis=1)
        usable = slope > 1e-3 * g0
        ds_dq = (
            np.where(usable[:, None], -(s0**2)[:, None] * dg, 0.0)
            / np.where(usable, slope, 1.0)[:, None]
        )
        blocked = ((q0 >= 1) & (ds_dq < 0)) | ((q0 <= -1) & (ds_dq > 0))
        direction = np.where(blocked, 0.0, -ds_dq)
        scale = np.abs(direction).max(axis=1)
        moving = scale > 0
        # the step moves the largest coordinate by tau
        step = direction * (tau[rows] / np.maximum(scale, _TINY))[:, None]
        q1 = np.clip(q0 + step, -1.0, 1.0)
        # s at q1: the Newton step of the incumbent plus the first-order change with q
        newton = np.where(usable, (s0 * g0 - 1) / np.where(usable, slope, 1.0), 0.0)
        s1 = s0 - newton + (ds_dq * (q1 - q0)).sum(axis=1)
        s1 = np.clip(s1, s0 / 1.1, 1.1 * s0)
        # a point is no smaller than its real part s max |q_i|: where that is not below the
        # best (by keep's margin) the trial could not be kept, and is not formed (a rejected
        # trial: tau shrinks)
        fits = np.flatnonzero(
            s1 * np.abs(q1).max(axis=1, initial=0.0) < best.size[rows] * (1 - 1e-12)
        )
        better = np.zeros(rows.size, dtype=bool)
        if fits.size:
            at = rows[fits]
            trial = _Point(parts.take(at), q1[fits], s1[fits], best.vector[at])
            better[fits] = best.keep(trial, at)
        tau[rows] = np.where(better, np.minimum(1.5 * tau[rows], 0.5), 0.2 * tau[rows])
        rows = rows[moving & (tau[rows] > 1e-6)]
    return best


def ascend(
    M: np.ndarray,
    structure: BlockStructure,
    delta: np.ndarray,
    lower: np.ndarray,
    *,
    directions: np.ndarray | None = None,
    iterations: int = 4,
    local: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Improve exact lower bounds of structures with real blocks by a local descent of the
    destabilising perturbation's size over its real parameters (purely real structures:
    :func:`_ascend_real`; structures without real blocks are returned unchanged).

    For real block values x the rest of the loop, Mc(x) = Mcc + Mcr Dr (I - Mrr Dr)^-1 Mrc,
    is closed exactly by a complex perturbation of size 1 / gamma(x): gamma = sigma_max(Mc) for
    one full block, its spectral radius for one repeated complex scalar, and for several
    complex blocks the largest eigenvalue modulus of Qc Mc with ``delta``'s unit directions Qc.
    Along a direction q in [-1, 1]^m the perturbation has size s where s gamma(s q) = 1 (the
    real part is s q, at most s). s(q) is minimised by projected gradient steps on q with
    Newton's method on s, from ``delta``'s direction, q = 0 and the vertices of the box, and
    from the narrow windows where the real part nearly closes the loop alone (see
    :func:`_spike`). Every point visited is an exact perturbation; the smallest is kept, and
    kept only where I - M Delta is singular to rounding.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        Square-layout matrices.
    structure : BlockStructure
        With at least one real and one complex block.
    delta : ndarray, shape (S, N, N)
        Exact perturbations (zero where none is known).
    lower : ndarray, shape (S,)
        Their bounds 1 / sigma_max(delta) (0 where none).
    directions : ndarray, shape (S, m), optional
        More starting directions of the m real blocks' values (for example those of a
        neighbouring frequency's perturbation), in [-1, 1].
    iterations : int, optional
        Projected gradient steps.
    local : bool, optional
        Start only from ``delta``'s direction and the vertex of the box in its orthant (and
        ``directions``): a polish of perturbations known to be near mu (within the upper
        bound's tolerance), several times cheaper than every vertex of the box. Needs
        ``lower`` > 0.

    Returns
    -------
    lower, delta : ndarray, shapes (S,) and (S, N, N)
        Never smaller than the given bounds.
    """
    S, N, _ = M.shape
    if not structure.has_real:
        return lower, delta
    if all(b.kind == "real" for b in structure.blocks):
        return _ascend_real(M, structure, delta, lower, directions, local=local)
    Qc = _unit_directions(delta, structure) if _closing_needs_directions(structure) else None
    parts = _Parts(M, structure, Qc)
    m = parts.m
    known = lower > 0
    size0 = np.where(known, 1 / np.where(known, lower, 1), np.inf)
    q = _starts(delta, lower, structure, directions, local)
    k = q.shape[0] // S
    rows = np.tile(np.arange(S), k)
    tiled = parts.take(rows)
    # the scale starts at the given bound, or where none, at the complex part alone (or at
    # 1 / |M|_F where that does not close the loop)
    s = size0[rows]
    unknown = np.flatnonzero(~known[rows])
    if unknown.size:
        zero = np.zeros(unknown.size)
        alone = _Point(tiled.take(unknown), np.zeros((unknown.size, m)), zero, None)
        norm = np.sqrt((np.abs(M[rows[unknown]]) ** 2).sum(axis=(1, 2)))
        fallback = 1 / np.maximum(norm, _TINY)
        s[unknown] = np.where(np.isfinite(alone.size), alone.size, fallback)
    point = _newton(tiled, _Point(tiled, q, s, None), 1, 2.0)
    point = _spike(tiled, point)
    # the best few starts of each matrix descend, where some start improved on the bound
    # given (elsewhere that bound already wins from every start)
    order = np.argsort(point.size.reshape(k, S), axis=0)[: min(_DESCENTS, k)]
    promising = point.size.reshape(k, S).min(axis=0) < size0 * (1 - 1e-9)
    chosen = (order[:, promising] * S + np.flatnonzero(promising)).ravel()
    descended = _descend(tiled.take(chosen), point.take(chosen), iterations)
    point.keep(descended, chosen)
    point = point.take(point.size.reshape(k, S).argmin(axis=0) * S + np.arange(S))
    better = np.isfinite(point.size) & (point.size < size0)
    new = np.zeros((S, N, N), complex)
    new[:, parts.r, parts.r] = (point.s[:, None] * point.q)[:, parts.real_owner]
    safe = np.where(better, point.gamma, 1.0)
    new[:, parts.c[:, None], parts.c[None, :]] = _unit(parts, point) / safe[:, None, None]
    # A candidate whose complex part did not normalise (a zero direction: 0 / 0) is no
    # perturbation: never a bound, and kept out of the SVD below, which would not converge.
    finite = np.isfinite(new).all(axis=(1, 2))
    better &= finite
    new[~finite] = 0.0
    better = _singular(M, new, better)
    lower = np.where(better, 1 / np.where(better, point.size, 1), lower)
    delta = np.where(better[:, None, None], new, delta)
    return lower, delta


def _starts(
    delta: np.ndarray,
    lower: np.ndarray,
    structure: BlockStructure,
    directions: np.ndarray | None,
    local: bool = False,
) -> np.ndarray:
    """Starting directions q (k S, m) of the real blocks, start by start: ``delta``'s real
    values times ``lower`` (zero where none is known), the vertices of the box (all of them up
    to ``_ALL_VERTICES`` real blocks, else the two all-equal ones; ``local``: the one of the
    known values' orthant), then ``directions``."""
    S = delta.shape[0]
    r0 = np.array([b.start for b in structure.blocks if b.kind == "real"])
    m = r0.size
    q_known = np.real(delta[:, r0, r0]) * lower[:, None]
    extra = [] if directions is None else [np.clip(directions, -1.0, 1.0)]
    if local:
        # near the known perturbation: the vertex of its orthant only
        return np.concatenate([q_known, np.where(q_known < 0, -1.0, 1.0), *extra])
    if m <= _ALL_VERTICES:
        vertices = np.array(np.meshgrid(*[[-1.0, 1.0]] * m, indexing="ij")).reshape(m, -1).T
    else:
        vertices = np.array([np.ones(m), -np.ones(m)])
    return np.concatenate([q_known, np.repeat(vertices, S, axis=0), *extra])


def _singular(M: np.ndarray, delta: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
    """Where I - M Delta is singular to rounding (an exact perturbation), shape (S,); with
    ``where`` (S,) bool, tested only there and False elsewhere (the SVDs of the rows that are no
    candidate are not formed: each row's test is its own, the same to the last bit)."""
    if where is not None:
        exact = np.zeros(M.shape[0], dtype=bool)
        rows = np.flatnonzero(where)
        if rows.size:
            exact[rows] = _singular(M[rows], delta[rows])
        return exact
    N = M.shape[-1]
    residual = np.linalg.svd(np.eye(N) - M @ delta, compute_uv=False)[:, -1]
    # the scale of I - M Delta's rounding errors (Frobenius norms bound the spectral ones)
    size = np.sqrt((np.abs(M) ** 2).sum(axis=(1, 2)) * (np.abs(delta) ** 2).sum(axis=(1, 2)))
    return residual <= 1e-9 * (1 + size)


def _closing_needs_directions(structure: BlockStructure) -> bool:
    return sum(b.kind != "real" for b in structure.blocks) > 1


def _unit_directions(delta: np.ndarray, structure: BlockStructure) -> np.ndarray:
    """The complex blocks of delta, each scaled to norm 1 (a unit default where zero)."""
    S = delta.shape[0]
    blocks = [b for b in structure.blocks if b.kind != "real"]
    nc = sum(b.size for b in blocks)
    Qc = np.zeros((S, nc, nc), complex)
    k = 0
    for blk in blocks:
        sl = slice(k, k + blk.size)
        part = delta[:, blk.slots, blk.slots]
        norm = np.linalg.norm(part, ord=2, axis=(1, 2))
        default = np.eye(blk.size)
        if blk.kind == "full":
            default = np.outer(default[0], default[0])
        safe = np.where(norm > 0, norm, 1.0)[:, None, None]
        Qc[:, sl, sl] = np.where((norm > 0)[:, None, None], part / safe, default)
        k += blk.size
    return Qc


def _real_eigen(
    Mrr: np.ndarray, q: np.ndarray, collect: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalue of Dq Mrr nearest ``target`` (S,) and its gradient in q (S, m).

    The eigenvalue is tracked from ``target`` by two-sided Rayleigh quotient iteration (a few
    small inverses, several times cheaper than ``eig`` on the many tiny matrices of the
    ascent); the rows where it does not converge to rounding get ``eig``'s eigenvalue nearest
    ``target``.
    """
    A = (q @ collect.T)[:, :, None] * Mrr
    lam, right, left, ok = _tracked_eigen(A, target)
    rows = np.flatnonzero(~ok)
    if rows.size:
        ev, V = np.linalg.eig(A[rows])
        k = np.abs(ev - target[rows, None]).argmin(axis=1)
        idx = np.arange(rows.size)
        lam[rows], right[rows] = ev[idx, k], V[idx, :, k]
        left[rows] = _left_eigenvector(V, k)
    return lam, (left * np.einsum("sij,sj->si", Mrr, right)) @ collect


def _tracked_eigen(
    A: np.ndarray, target: np.ndarray, iterations: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue of A (S, n, n) near ``target`` (S,) by two-sided Rayleigh quotient
    iteration: eigenvalue, right eigenvector v, left one w (w A = lam w, w . v = 1), and where
    it converged (both residuals within 1e-13 of ||A||_F, w . v well away from 0)."""
    S, n, _ = A.shape
    eye = np.eye(n)
    norm = np.sqrt((np.abs(A) ** 2).sum(axis=(1, 2)))
    # a zero matrix (no eigenvalue to track) is left to eig, as identity here
    zero = ~(norm > 0)
    A = np.where(zero[:, None, None], eye, A)
    norm = np.where(zero, 1.0, norm)
    # every shift just off its estimate: an exactly singular inverse would stop the batch
    offset = 1e-9 * (1 + 1j) * norm
    shift = target + offset
    v = np.broadcast_to(_GENERIC[:n], (S, n)).astype(complex)
    w = np.conj(v)
    lam = shift
    with np.errstate(all="ignore"):
        try:
            for _ in range(iterations):
                B = np.linalg.inv(A - shift[:, None, None] * eye)
                for _ in range(2):
                    v = (B @ v[:, :, None])[:, :, 0]
                    v /= np.sqrt((np.abs(v) ** 2).sum(axis=1, keepdims=True))
                    w = (w[:, None, :] @ B)[:, 0, :]
                    w /= np.sqrt((np.abs(w) ** 2).sum(axis=1, keepdims=True))
                Av = (A @ v[:, :, None])[:, :, 0]
                wv = (w * v).sum(axis=1)
                lam = (w * Av).sum(axis=1) / wv
                shift = np.where(np.isfinite(lam), lam + offset, shift)
        except np.linalg.LinAlgError:
            return lam, v, w, np.zeros(S, dtype=bool)
        wA = (w[:, None, :] @ A)[:, 0, :]
        residual = np.maximum(
            vector_norm(Av - lam[:, None] * v, 1),
            vector_norm(wA - lam[:, None] * w, 1),
        )
        ok = ~zero & np.isfinite(lam) & (residual <= 1e-13 * norm) & (np.abs(wv) > 1e-6)
        left = w / np.where(ok, wv, 1.0)[:, None]
    return lam, v, np.where(ok[:, None], left, 0.0), ok


def _make_real(
    Mrr: np.ndarray, q: np.ndarray, lam: np.ndarray, collect: np.ndarray, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm Newton steps on Im lam(q) = 0 within [-1, 1], tracking the eigenvalue
    nearest ``lam``; returns q and lam, q scaled to |q|_inf = 1 (lam with it)."""
    for _ in range(steps):
        lam, g = _real_eigen(Mrr, q, collect, lam)
        gi = np.imag(g)
        push = gi * lam.imag[:, None]
        free = ~(((q >= 1) & (push < 0)) | ((q <= -1) & (push > 0)))
        gi = np.where(free, gi, 0.0)
        # rows already real stay, and rows whose eigenvector breaks down (gradient not finite);
        # the others take the step, at most 0.5 in any coordinate
        with np.errstate(over="ignore", invalid="ignore"):
            gg = (gi**2).sum(axis=1)
        need = (np.abs(lam.imag) > 1e-13 * np.abs(lam)) & np.isfinite(gg)
        gi = np.where(need[:, None], gi, 0.0)
        step = (
            np.where(need, lam.imag / np.maximum(np.where(need, gg, 1.0), _TINY), 0.0)[:, None] * gi
        )
        step /= np.maximum(1.0, 2 * np.abs(step).max(axis=1, keepdims=True))
        q = np.clip(q - step, -1.0, 1.0)
    lam, _ = _real_eigen(Mrr, q, collect, lam)
    top = np.abs(q).max(axis=1)
    top = np.where(top > 0, top, 1.0)
    return q / top[:, None], lam / top


def _ascend_real(
    M: np.ndarray,
    structure: BlockStructure,
    delta: np.ndarray,
    lower: np.ndarray,
    directions: np.ndarray | None,
    iterations: int = 20,
    local: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Improve exact lower bounds of purely real structures by ascent of the real eigenvalue.

    With Q = diag(q_i I) (q in [-1, 1]^m, one value per block) and lambda a real positive
    eigenvalue of Q M, Delta = Q / lambda makes I - M Delta singular and has size
    |q|_inf / lambda. The ascent raises Re lambda by projected gradient steps along
    Im lambda = const, restores Im lambda = 0 by minimum-norm Newton steps and rescales q to
    |q|_inf = 1, from ``delta``'s direction and the vertices of the box. Points are kept only
    where Im lambda vanishes to 1e-12 relative, and the result only where I - M Delta is
    singular to rounding.

    Parameters and returns are those of :func:`ascend`.
    """
    S, N, _ = M.shape
    blocks = structure.blocks
    m = len(blocks)
    owner = np.repeat(np.arange(m), [b.size for b in blocks])
    collect = (owner[:, None] == np.arange(m)[None, :]).astype(float)
    known = lower > 0
    q = _starts(delta, lower, structure, directions, local)
    if m <= _ALL_EDGES and not local:
        # the real eigenvalue is often largest on an edge or face of the box, where some values
        # are interior: the midpoints of the edges and faces start too
        grid = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * m, indexing="ij")).reshape(m, -1).T
        sides = grid[(np.abs(grid).max(axis=1) == 1) & (grid == 0).any(axis=1)]
        q = np.concatenate([q, np.repeat(sides, S, axis=0)])
    k = q.shape[0] // S
    rows = np.tile(np.arange(S), k)
    Mt = M[rows]
    # the eigenvalue followed: the given one, else the one closest to the positive real axis
    ev = np.linalg.eigvals((q @ collect.T)[:, :, None] * Mt)
    score = np.real(ev) - 10 * np.abs(np.imag(ev))
    lam = ev[np.arange(rows.size), score.argmax(axis=1)]
    lam = np.where(known[rows] & (np.arange(rows.size) < S), np.tile(lower, k) + 0j, lam)
    q, lam = _make_real(Mt, q, lam, collect, _REAL_FIRST_STEPS)

    def value(lam: np.ndarray) -> np.ndarray:
        real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
        return np.where(real & (lam.real > 0), lam.real, 0.0)

    best = value(lam)
    best_q = q.copy()
    tau = np.full(rows.size, 0.1)
    # the ascent from the _REAL_ASCENTS best starts of each matrix (its cost is the many small
    # eigenproblems: from every start it was half of mu's time on a purely real stack)
    order = np.argsort(-best.reshape(k, S), axis=0)[: min(_REAL_ASCENTS, k)]
    chosen = (order * S + np.arange(S)).ravel()
    active = np.sort(chosen[best[chosen] > 0])
    for _ in range(iterations):
        if active.size == 0:
            break
        qa, la = best_q[active], best[active] + 0j
        lam_a, g = _real_eigen(Mt[active], qa, collect, la)
        gr, gi = np.real(g), np.imag(g)
        blocked = ((qa >= 1) & (gr > 0)) | ((qa <= -1) & (gr < 0))
        gi_f = np.where(blocked, 0.0, gi)
        gr_f = np.where(blocked, 0.0, gr)
        along = (gr_f * gi_f).sum(axis=1) / np.maximum((gi_f**2).sum(axis=1), _TINY)
        d = gr_f - along[:, None] * gi_f
        scale = np.abs(d).max(axis=1)
        moving = scale > 1e-14 * np.abs(lam_a)
        q1 = np.clip(qa + d * (tau[active] / np.maximum(scale, _TINY))[:, None], -1.0, 1.0)
        q1, lam1 = _make_real(Mt[active], q1, lam_a, collect, 3)
        v1 = value(lam1)
        better = v1 > best[active] * (1 + 1e-12)
        take = active[better]
        best[take], best_q[take] = v1[better], q1[better]
        tau[active] = np.where(better, np.minimum(1.5 * tau[active], 0.5), 0.2 * tau[active])
        active = active[moving & (tau[active] > 1e-6)]
    pick = best.reshape(k, S).argmax(axis=0) * S + np.arange(S)
    value_new, q_new = best[pick], best_q[pick]
    better = value_new > lower
    new = np.zeros((S, N, N), complex)
    idx = np.arange(N)
    new[:, idx, idx] = (q_new @ collect.T) / np.where(better, value_new, 1.0)[:, None]
    better = _singular(M, new, better)
    return np.where(better, value_new, lower), np.where(better[:, None, None], new, delta)


def exact_lower_bound(
    M: np.ndarray, structure: BlockStructure, *, directions: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A lower bound on mu with its exact perturbation, without the upper bound's work.

    The power iteration (two starts) then :func:`ascend`, on M scaled to unit Frobenius norm.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        Square-layout matrices (:meth:`BlockStructure.pad`).
    structure : BlockStructure
        The block structure.
    directions : ndarray, shape (S, m), optional
        Starting directions of the real blocks' values (see :func:`ascend`).

    Returns
    -------
    lower : ndarray, shape (S,)
        1 / sigma_max(delta), 0 where no perturbation was found.
    delta : ndarray, shape (S, N, N)
        Perturbations in the structure with det(I - M delta) = 0 (zero where none).
    """
    S = M.shape[0]
    scale = np.sqrt(np.sum(np.abs(M) ** 2, axis=(1, 2)))
    live = scale > 0
    Ms = np.where(live[:, None, None], M / np.where(live, scale, 1.0)[:, None, None], 0)
    lower, delta, _ = lower_bound(Ms, structure, np.ones((S, len(structure.blocks))), 2)
    if structure.has_real:
        lower, delta = ascend(Ms, structure, delta, lower, directions=directions)
    safe = np.where(live, scale, 1.0)[:, None, None]
    lower = np.where(live, lower * scale, 0.0)
    return lower, np.where((lower > 0)[:, None, None], delta / safe, 0)
