"""The method of centres on the D-G upper bound of mu (Boyd and El Ghaoui 1993), vectorised.

For a level t above the optimum, Newton's method finds the analytic centre of
{t D - A(D, G) > 0, D > 0, trace D = N} (A = M^H D M + j (G M - M^H G), D and G in the basis of
:class:`flexsat.robust.scalings.Scalings`), and the level is lowered towards the bound reached
there. After every level the problem is posed again in coordinates where the current D is I
(M balanced by D^1/2), which reaches optimal scalings far from the start. It handles what
Newton's method on the bound (:mod:`flexsat.robust.newton`) cannot: clusters of any size at the
optimum. It is slower, and serves as the fallback for the entries Newton's method leaves without
a certificate of optimality.

Stopping: the dual matrix W = Z^-1 at a centre gives a lower bound on the optimum by weak
duality when the structure has no G scaling (:func:`_dual_bound`); with G scalings it is not
one (W need not be orthogonal to the G directions), so there the iteration stops only where the
bound has stalled, the level has met it, or the lower bound on mu meets it.

Newton's steps need the gradient and Hessian of -log det(t D - A) and -log det D. On small
structures they are formed densely (W dZ_k for every basis matrix, K^2 N^2 per matrix); where
K^2 N^2 is large (a repeated scalar of 8 with full D and G: K = 136) they are gathered from the
entries of W, M W and M W M^H (:class:`_EntryTerms`, O(K^2) per matrix): the same numbers,
regrouped. With G scalings each recentred level amplifies rounding (about 1000x), so the two
paths, like two roundings of M, end at different points of a flat optimum: both certified.
"""

from __future__ import annotations

import numpy as np

from flexsat.robust.scalings import Scalings, hermitian

__all__ = ["minimise_by_centres"]

_TINY = 1e-300
# weight of the level constraint's barrier (times N), the fraction of the level's distance to
# the current bound that is kept, and the Newton steps per centring
_WEIGHT = 1.0
_THETA = 0.2
_NEWTON_STEPS = 8
_CENTRING = 0.1
_STALL_ITERATIONS = 5
# |G parameters|^2 below this (times the start's) keeps the feasible set bounded
_G_RADIUS2 = 1e8
# K^2 N^2 above which the gradient and Hessian are gathered from entries (see _Basis)
_SPARSE_ABOVE = 100_000
# gathered entries per call of _EntryTerms._terms: two drive-angle matrices (0.088 ms each
# against 0.100 one at a time and 0.17-0.45 three to twelve at a time: they leave the cache)
_CHUNK = 48_000


def _combine(x: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Sum_k x[s, k] basis[s, k] -> (S, N, N), or with a basis (K, N, N) shared by the stack."""
    S, K = x.shape
    N = basis.shape[-1]
    if basis.ndim == 3:
        return (x @ basis.reshape(K, N * N)).reshape(S, N, N)
    return np.einsum("sk,skn->sn", x.astype(complex), basis.reshape(S, K, N * N)).reshape(S, N, N)


def _max_generalised_eigenvalue(A: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Largest lambda with det(A - lambda D) = 0 for Hermitian A and D > 0, shape (S,); inf
    where D is not safely positive definite (such a point certifies nothing)."""
    D = np.where(np.isfinite(D), D, 0)
    w, U = np.linalg.eigh(hermitian(D))
    T = U / np.sqrt(np.maximum(w, _TINY))[:, None, :]
    with np.errstate(all="ignore"):
        C = hermitian(np.conj(np.swapaxes(T, -1, -2)) @ A @ T)
    valid = (w[:, 0] > 1e-13 * w[:, -1]) & np.all(np.isfinite(C), axis=(1, 2))
    lam = np.linalg.eigvalsh(np.where(valid[:, None, None], C, 0))[:, -1]
    return np.where(valid, lam, np.inf)


def _log_det_terms(Z: np.ndarray, dZ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (S, K) and Hessian (S, K, K) of -log det Z(x), Z affine with dZ/dx_k = dZ[:, k]
    (the dense path: P_k = Z^-1 dZ_k, grad_k = -tr P_k, H_kl = tr(P_k P_l))."""
    S, K, N, _ = dZ.shape
    W = _inverse(Z)
    # one (N x N) @ (N x K N) product per matrix: many stacked small products are slow
    side = np.swapaxes(dZ, 1, 2).reshape(S, N, K * N)
    P = np.swapaxes((W @ side).reshape(S, N, K, N), 1, 2)
    grad = -np.real(np.einsum("skii->sk", P))
    # tr(P_k P_l) as an inner product of P_k with the transpose of P_l
    hess = np.real(
        P.reshape(S, K, N * N) @ np.swapaxes(P, 2, 3).reshape(S, K, N * N).swapaxes(1, 2)
    )
    return grad, hess


def _inverse(Z: np.ndarray) -> np.ndarray:
    """Inverse of each matrix; NaN for the singular ones (their rows then make no step)."""
    try:
        return np.linalg.inv(Z)
    except np.linalg.LinAlgError:
        out = np.full_like(Z, np.nan)
        for i, Zi in enumerate(Z):
            try:
                out[i] = np.linalg.inv(Zi)
            except np.linalg.LinAlgError:
                pass
        return out


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve each system A x = b (S, K, K), (S, K); NaN where A is singular."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan)
        for i in range(len(A)):
            try:
                out[i] = np.linalg.solve(A[i], b[i])
            except np.linalg.LinAlgError:
                pass
        return out


def _entries(E: np.ndarray) -> list[list[tuple[int, int, complex]]]:
    """The nonzero entries (a, b, E_k[a, b]) of each basis matrix of E (K, N, N)."""
    out: list[list[tuple[int, int, complex]]] = [[] for _ in range(E.shape[0])]
    for k, a, b in zip(*np.nonzero(E), strict=True):
        out[k].append((int(a), int(b), complex(E[k, a, b])))
    return out


_H = np.sqrt(0.5)
# a basis coefficient read as h, j h or 1 (Scalings writes them exactly)
_EXACT = 1e-15


class _Layout:
    """One basis (D's or G's) in terms of the elementary directions of its entries.

    The directions are e_a e_a^T on the diagonal entries ("diag") and, on each entry (a, b)
    above the diagonal, h (e_ab + e_ba) ("re") and j h (e_ab - e_ba) ("im"), h = sqrt(1/2):
    the repeated scalars' basis matrices are such directions, and a full block's I / sqrt(n)
    is a combination of diagonal ones. ``supported`` is False for any other basis.

    Attributes
    ----------
    diag : ndarray of int, shape (nd,)
        The slots of the diagonal entries.
    upper : ndarray of int, shape (nu, 2)
        The entries (a, b), a < b.
    one, one_at : ndarray of int
        The parameters that are one direction (coefficient 1), and that direction's index in
        the layout [diag, re, im] (size nd + 2 nu).
    wide, wide_map : ndarray
        The other parameters and their rows of coefficients on the directions.
    """

    def __init__(self, E: np.ndarray) -> None:
        rows = _entries(E)
        diag: dict[int, int] = {}
        upper: dict[tuple[int, int], int] = {}
        kinds: list[tuple[str, object, complex]] = []
        self.supported = True
        for entries in rows:
            if all(a == b for a, b, _ in entries):
                for a, _, _ in entries:
                    diag.setdefault(a, len(diag))
                kinds.append(("diag", [(a, c) for a, _, c in entries], 1.0))
                continue
            if len(entries) != 2:
                self.supported = False
                break
            (a, b, c), (a2, b2, c2) = sorted(entries)
            if (a2, b2) != (b, a) or abs(c2 - np.conj(c)) > _EXACT:
                self.supported = False
                break
            upper.setdefault((a, b), len(upper))
            if abs(c - _H) <= _EXACT:
                kinds.append(("re", (a, b), 1.0))
            elif abs(c - 1j * _H) <= _EXACT:
                kinds.append(("im", (a, b), 1.0))
            else:
                self.supported = False
                break
        self.diag = np.array(list(diag), dtype=int)
        self.upper = np.array(list(upper), dtype=int).reshape(-1, 2)
        nd, nu = self.diag.size, len(upper)
        self.size = nd + 2 * nu
        one, one_at, wide, wide_map = [], [], [], []
        if self.supported:
            for k, (kind, where, _) in enumerate(kinds):
                if kind == "re":
                    one.append(k)
                    one_at.append(nd + upper[where])
                elif kind == "im":
                    one.append(k)
                    one_at.append(nd + nu + upper[where])
                elif len(where) == 1 and abs(where[0][1] - 1.0) <= _EXACT:
                    one.append(k)
                    one_at.append(diag[where[0][0]])
                else:
                    row = np.zeros(self.size)
                    for a, c in where:
                        if abs(np.imag(c)) > _EXACT:
                            self.supported = False
                        row[diag[a]] += np.real(c)
                    wide.append(k)
                    wide_map.append(row)
        self.count = len(rows)
        self.one, self.one_at = np.array(one, dtype=int), np.array(one_at, dtype=int)
        self.wide = np.array(wide, dtype=int)
        self.wide_map = np.array(wide_map).reshape(-1, self.size)

    @property
    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of the row entries: the diagonal ones, then those above."""
        return (
            np.concatenate([self.diag, self.upper[:, 0]]),
            np.concatenate([self.diag, self.upper[:, 1]]),
        )

    @property
    def columns(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of the column entries: the diagonal ones, those above, their transposes."""
        a, b = self.rows
        return np.concatenate([a, self.upper[:, 1]]), np.concatenate([b, self.upper[:, 0]])


def _real_block(
    H: np.ndarray, rows: _Layout, cols: _Layout, out: np.ndarray, rotate: bool = False
) -> None:
    """The real Hessian block (rows' directions x cols') from H (S, rows' row entries, cols'
    column entries) over elementary matrices, H[o, q] = tr(W dZ_o W dZ_q).

    Where dZ_(b,a) = dZ_(a,b)^H (every direction here), H[pi o, pi q] = conj(H[o, q]) for the
    transposition pi, which gives the rows of the transposed entries: with h^2 = 1/2,
    H(re_o, re_q) = Re(H[o, q] + H[o, pi q]), H(re_o, im_q) = -Im(H[o, q] - H[o, pi q]),
    H(im_o, re_q) = -Im(H[o, q] + H[o, pi q]), H(im_o, im_q) = -Re(H[o, q] - H[o, pi q]), and on a
    diagonal o or q the factors sqrt(2) Re, -sqrt(2) Im. ``rotate``: H holds j times the forms
    (Re(-j z) = Im z, Im(-j z) = -Re z).
    """
    real, imag = (np.imag, lambda z: -np.real(z)) if rotate else (np.real, np.imag)
    nd, nu = rows.diag.size, rows.upper.shape[0]
    md, mu = cols.diag.size, cols.upper.shape[0]
    r2 = np.sqrt(2.0)
    cd = H[..., :md]
    out[..., :nd, :md] = real(cd[..., :nd, :])
    out[..., nd : nd + nu, :md] = r2 * real(cd[..., nd:, :])
    out[..., nd + nu :, :md] = -r2 * imag(cd[..., nd:, :])
    if mu:
        up, low = H[..., md : md + mu], H[..., md + mu :]
        total, diff = up + low, up - low
        out[..., :nd, md : md + mu] = _H * real(total[..., :nd, :])
        out[..., :nd, md + mu :] = -_H * imag(diff[..., :nd, :])
        out[..., nd : nd + nu, md : md + mu] = real(total[..., nd:, :])
        out[..., nd : nd + nu, md + mu :] = -imag(diff[..., nd:, :])
        out[..., nd + nu :, md : md + mu] = -imag(total[..., nd:, :])
        out[..., nd + nu :, md + mu :] = -real(diff[..., nd:, :])


def _real_gradient(g: np.ndarray, layout: _Layout) -> np.ndarray:
    """-Re sum_e c_e g_e per direction from g over the row entries, g[pi o] = conj(g[o])."""
    nd = layout.diag.size
    up = g[:, nd:]
    return np.concatenate(
        [-np.real(g[:, :nd]), -np.sqrt(2.0) * np.real(up), np.sqrt(2.0) * np.imag(up)], axis=1
    )


class _Collapse:
    """From the directions of [D layout, G layout] to the parameters (Scalings' order)."""

    def __init__(self, layouts: list[_Layout]) -> None:
        offsets = np.cumsum([0] + [lay.size for lay in layouts])
        counts = np.cumsum([0] + [lay.count for lay in layouts])
        self.size, self.count = int(offsets[-1]), int(counts[-1])
        one = [lay.one + c0 for lay, c0 in zip(layouts, counts, strict=False)]
        at = [lay.one_at + o0 for lay, o0 in zip(layouts, offsets, strict=False)]
        self.one, self.one_at = np.concatenate(one), np.concatenate(at)
        wide, rows = [], []
        for lay, c0, o0 in zip(layouts, counts, offsets, strict=False):
            for k, row in zip(lay.wide, lay.wide_map, strict=True):
                full = np.zeros(self.size)
                full[o0 : o0 + lay.size] = row
                wide.append(k + c0)
                rows.append(full)
        self.wide = np.array(wide, dtype=int)
        self.wide_map = np.array(rows).reshape(-1, self.size)
        # parameter k is row order[k] of [one..., wide...]
        order = np.empty(self.count, dtype=int)
        order[np.concatenate([self.one, self.wide])] = np.arange(self.count)
        self.order = order
        if not self.wide.size:
            # one take of the flattened Hessian
            self.flat = (
                self.one_at[order][:, None] * self.size + self.one_at[order][None, :]
            ).ravel()

    def gradient(self, g: np.ndarray) -> np.ndarray:
        """The parameters' gradient (S, K) from the directions' (S, size)."""
        if not self.wide.size:
            return g[:, self.one_at[self.order]]
        return np.concatenate([g[:, self.one_at], g @ self.wide_map.T], axis=1)[:, self.order]

    def hessian(self, H: np.ndarray) -> np.ndarray:
        """The parameters' Hessian (S, K, K) from the directions' (S, size, size)."""
        S = H.shape[0]
        if not self.wide.size:
            return np.take(H.reshape(S, -1), self.flat, axis=1).reshape(S, self.count, self.count)
        rows = np.concatenate([np.take(H, self.one_at, axis=1), self.wide_map @ H], axis=1)
        both = np.concatenate([np.take(rows, self.one_at, axis=2), rows @ self.wide_map.T], axis=2)
        return both[:, self.order][:, :, self.order]


class _EntryTerms:
    """Gradient and Hessian of -log det Z for Z = lev D(x) - A(x) (or Z = D(x)), gathered from
    the entries of W = Z^-1, M W and M W M^H: no dZ_k.

    With C = [sqrt(lev) I; M] (2N x N), dZ = C^H E~ C for E~ = diag(E, -E) on a D basis matrix
    E and E~ = [[0, -j F], [j F, 0]] / sqrt(lev) on a G one, so tr(W dZ_k W dZ_l) =
    tr(E~_k X E~_l X) with X = C W C^H = [[lev W, sqrt(lev) W M^H], [sqrt(lev) M W, M W M^H]],
    and on elementary matrices tr(e_a e_b^T U e_c e_d^T V) = U_bc V_da: the Hessian over the
    entries (a, b) of the bases is sums of products of the blocks X_ij gathered at (b, c) and
    (d, a), O(K^2) per matrix against the dense path's O(K^2 N^2). Only the rows of the diagonal
    entries and of those above it are formed (:func:`_real_block`). The G parameters' rows and
    columns are scaled by 1 / sqrt(lev) at the end.

    Parameters
    ----------
    D, G : ndarray, shapes (K_D, N, N), (K_G, N, N)
        The bases; ``plain=True`` takes Z = D(x) (G unused, W the inverse of D).
    """

    def __init__(self, D: np.ndarray, G: np.ndarray, plain: bool = False) -> None:
        self.plain = plain
        self.layouts = [_Layout(D)] + ([] if plain or G.shape[0] == 0 else [_Layout(G)])
        self.supported = all(lay.supported for lay in self.layouts)
        if not self.supported:
            return
        self.n_d, self.n_g = D.shape[0], 0 if plain else G.shape[0]
        self.N = N = D.shape[-1]
        self.collapse = _Collapse(self.layouts)
        span = N if plain else 2 * N
        # flat indices in X (span x span) of X_ij[b_o, a_q] (G) and X_ij[b_q, a_o] (its partner)
        blocks = [(0, 0)] if plain else [(0, 0), (0, 1), (1, 0), (1, 1)]
        self.gathers = {}
        for x, rows in enumerate(self.layouts):
            for y, cols in enumerate(self.layouts):
                ra, rb = rows.rows
                ca, cb = cols.columns
                index = []
                for i, j in blocks:
                    index.append((rb[:, None] + i * N) * span + ca[None, :] + j * N)
                    index.append((cb[None, :] + i * N) * span + ra[:, None] + j * N)
                self.gathers[x, y] = np.stack(index)
        # D and G on the same entries (every block real): one gather serves the four blocks
        self.shared = len(self.layouts) > 1 and all(
            np.array_equal(self.gathers[0, 0], index) for index in self.gathers.values()
        )
        if self.shared:
            # (g, t) x (Y+, Y-, Z+, Z-) in the four N x N combinations of _shared_terms
            ra, rb = self.layouts[0].rows
            ca, cb = self.layouts[0].columns
            self.shared_index = np.stack(
                [
                    rb[None, :, None] * N + ca[None, None, :] + np.arange(4)[:, None, None] * N * N,
                    cb[None, None, :] * N + ra[None, :, None] + np.arange(4)[:, None, None] * N * N,
                ]
            )
            self._shared_layout()
        ra, rb = self.layouts[0].rows
        self.at = [(rb + i * N) * span + ra + j * N for i, j in blocks]
        if len(self.layouts) > 1:
            ga, gb = self.layouts[1].rows
            self.at_g = [(gb + i * N) * span + ga + j * N for i, j in blocks]

    def _shared_layout(self) -> None:
        """Where each (parameter, parameter) entry of the Hessian and each gradient entry is
        read in the real view of _shared_terms' arrays, and with which factor."""
        lay = self.layouts[0]
        nd, nu = lay.diag.size, lay.upper.shape[0]
        n_r, n_c = nd + nu, nd + 2 * nu
        direction = np.empty(lay.count, dtype=int)
        direction[lay.one] = lay.one_at
        kind = np.where(direction < nd, 0, np.where(direction < nd + nu, 1, 2))
        row = np.where(kind == 0, direction, nd + (direction - nd) % max(nu, 1))
        # each parameter twice: D's then G's
        kind, row = np.tile(kind, 2), np.tile(row, 2)
        x = np.repeat([0, 1], lay.count)
        upper = row - nd
        # its column among [diagonal, total, difference] (see _real_block)
        columns = np.stack([row, nd + upper, nd + nu + upper])
        h, r2 = _H, np.sqrt(2.0)
        select = np.array([[0, 1, 2], [0, 1, 2], [0, 1, 2]])
        part = np.array([[0, 0, 1], [0, 0, 1], [1, 1, 0]])
        factor = np.array([[1.0, h, -h], [r2, 1.0, -1.0], [-r2, -1.0, -1.0]])
        kr, kc = kind[:, None], kind[None, :]
        col = columns[select[kr, kc], np.arange(kind.size)[None, :]]
        self.hess_at = (
            ((((x[:, None] * 2 + x[None, :]) * n_r + row[:, None]) * n_c + col) * 2) + part[kr, kc]
        ).ravel()
        self.hess_factor = factor[kr, kc].ravel()
        # gradient: c0 = (lev W - R)[b, a] / sqrt(2), c1 = sqrt(lev) (Q - P)[b, a] / sqrt(2)
        g_part = np.array([[0, 0, 1], [1, 1, 0]])
        g_factor = np.array([[-r2, -2.0, 2.0], [r2, 2.0, 2.0]])
        self.grad_at = ((x * n_r + row) * 2 + g_part[x, kind]).ravel()
        self.grad_factor = g_factor[x, kind]
        ra, rb = lay.rows
        self.grad_index = np.stack(
            [rb * self.N + ra + self.N * self.N, rb * self.N + ra + 3 * self.N * self.N]
        )

    def _shared_terms(
        self, W: np.ndarray, M: np.ndarray, lev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``_terms`` where D and G have the same entries (every block real), from eight
        products instead of sixteen, and one gather of their real and imaginary parts into the
        parameters' order (with the factors of _real_block, and 1 / sqrt(lev) on G's).

        With Y+- = (X00 +- X11) / sqrt(2), Z+- = (X01 +- X10) / sqrt(2), each gathered as g (at
        (b_o, a_q)) and t (at (b_q, a_o)): DD = u + v and GG = u - v for u = gY+ tY+ - gZ+ tZ+,
        v = gY- tY- + gZ- tZ-; DG = -j (e - f) and GD = j (e + f) for e = gY+ tZ+ - gZ+ tY+,
        f = gY- tZ- + gZ- tY- (expand X00 = (Y+ + Y-) / sqrt(2), ... in the sixteen-product forms
        of ``_terms``)."""
        S, N = W.shape[0], self.N
        h = _H
        P = M @ W
        R = P @ np.conj(np.swapaxes(M, 1, 2))
        Q = np.conj(np.swapaxes(P, 1, 2))
        lW = lev[:, None, None] * W
        root = np.sqrt(lev)
        rh = (h * root)[:, None, None]
        combos = np.empty((S, 4, N, N), dtype=complex)
        np.add(lW, R, out=combos[:, 0])
        np.subtract(lW, R, out=combos[:, 1])
        np.add(Q, P, out=combos[:, 2])
        np.subtract(Q, P, out=combos[:, 3])
        combos[:, :2] *= h
        combos[:, 2:] *= rh[:, None]
        flat = combos.reshape(S, 4 * N * N)
        index = self.shared_index
        n_r, n_c = index.shape[2:]
        F = np.take(flat, index.reshape(2, -1), axis=1)
        g = F[:, 0].reshape(S, 4, n_r, n_c)
        t = F[:, 1].reshape(S, 4, n_r, n_c)
        blocks = np.empty((S, 2, 2, n_r, n_c), dtype=complex)
        u = g[:, 0] * t[:, 0]
        u -= g[:, 2] * t[:, 2]
        v = g[:, 1] * t[:, 1]
        v += g[:, 3] * t[:, 3]
        np.add(u, v, out=blocks[:, 0, 0])
        np.subtract(u, v, out=blocks[:, 1, 1])
        e = g[:, 0] * t[:, 2]
        e -= g[:, 2] * t[:, 0]
        f = g[:, 1] * t[:, 3]
        f += g[:, 3] * t[:, 1]
        np.subtract(e, f, out=blocks[:, 0, 1])
        np.add(e, f, out=blocks[:, 1, 0])
        s = 1.0 / root
        blocks[:, 0, 1] *= (-1j * s)[:, None, None]
        blocks[:, 1, 0] *= (1j * s)[:, None, None]
        blocks[:, 1, 1] *= (s * s)[:, None, None]
        # columns: diagonal, above (-> their sum with the transposes), transposes (-> difference)
        nd, nu = self.layouts[0].diag.size, self.layouts[0].upper.shape[0]
        up, low = blocks[..., nd : nd + nu], blocks[..., nd + nu :]
        total = up + low
        np.subtract(up, low, out=low)
        up[...] = total
        hess = np.take(blocks.reshape(S, -1).view(float), self.hess_at, axis=1)
        hess *= self.hess_factor
        K = 2 * self.layouts[0].count
        c = np.take(flat, self.grad_index, axis=1)
        grad = np.take(c.reshape(S, -1).view(float), self.grad_at, axis=1) * self.grad_factor
        grad[:, self.n_d :] *= s[:, None]
        return grad, hess.reshape(S, K, K)

    def terms(
        self, W: np.ndarray, M: np.ndarray | None = None, lev: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gradient (S, K) and Hessian (S, K, K) of -log det Z at W = Z^-1 (Hermitian, S x N x
        N); M (S, N, N) and the level lev (S,) > 0 unless ``plain``.

        A few matrices at a time: the gathered products of a large structure then stay in the
        cache (several times faster per matrix than the whole stack at once)."""
        S = W.shape[0]
        if self.shared:
            entries = self.shared_index.size
        else:
            entries = max(index.size for index in self.gathers.values())
        chunk = max(1, _CHUNK // entries)
        if S <= chunk:
            return self._terms(W, M, lev)
        K = self.collapse.count
        grad, hess = np.empty((S, K)), np.empty((S, K, K))
        for i in range(0, S, chunk):
            part = slice(i, i + chunk)
            grad[part], hess[part] = self._terms(
                W[part], None if M is None else M[part], None if lev is None else lev[part]
            )
        return grad, hess

    def _terms(
        self, W: np.ndarray, M: np.ndarray | None, lev: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.shared:
            return self._shared_terms(W, M, lev)
        S, N = W.shape[0], self.N
        if self.plain:
            flat = W.reshape(S, N * N)
        else:
            P = M @ W
            X = np.empty((S, 2 * N, 2 * N), dtype=complex)
            X[:, :N, :N] = lev[:, None, None] * W
            X[:, N:, :N] = np.sqrt(lev)[:, None, None] * P
            X[:, :N, N:] = np.conj(np.swapaxes(X[:, N:, :N], 1, 2))
            X[:, N:, N:] = P @ np.conj(np.swapaxes(M, 1, 2))
            flat = X.reshape(S, 4 * N * N)
        sizes = [lay.size for lay in self.layouts]
        H = np.empty((S, sum(sizes), sum(sizes)))
        starts = np.cumsum([0, *sizes])
        for (x, y), index in self.gathers.items():
            n_r, n_c = index.shape[1:]
            F = np.take(flat, index.reshape(-1, n_r * n_c), axis=1).reshape(S, -1, n_r, n_c)
            rotate = False
            if self.plain:
                block = F[:, 0] * F[:, 1]
            else:
                # F[:, 2 i] = X_ij[b_o, a_q], F[:, 2 i + 1] = X_ij[b_q, a_o] for ij = 00 01 10 11
                g00, t00, g01, t01, g10, t10, g11, t11 = np.moveaxis(F, 1, 0)
                if (x, y) == (0, 0):
                    terms = ((g00, t00, 1), (g11, t11, 1), (g01, t10, -1), (g10, t01, -1))
                elif (x, y) == (1, 1):
                    terms = ((g11, t00, 1), (g00, t11, 1), (g10, t10, -1), (g01, t01, -1))
                else:
                    # the D-G blocks are -j times these
                    rotate = True
                    if (x, y) == (0, 1):
                        terms = ((g00, t10, 1), (g01, t00, -1), (g10, t11, -1), (g11, t01, 1))
                    else:
                        terms = ((t00, g10, 1), (t01, g00, -1), (t10, g11, -1), (t11, g01, 1))
                block = np.multiply(terms[0][0], terms[0][1])
                work = np.empty_like(block)
                for u, v, sign in terms[1:]:
                    np.multiply(u, v, out=work)
                    if sign > 0:
                        block += work
                    else:
                        block -= work
            _real_block(
                block,
                self.layouts[x],
                self.layouts[y],
                H[:, starts[x] : starts[x + 1], starts[y] : starts[y + 1]],
                rotate,
            )
        if self.plain:
            g = [np.take(flat, self.at[0], axis=1)]
        else:
            g = [np.take(flat, self.at[0], axis=1) - np.take(flat, self.at[3], axis=1)]
            if len(self.layouts) > 1:
                y01, y10 = (np.take(flat, self.at_g[i], axis=1) for i in (1, 2))
                g.append(1j * (y01 - y10))
        grad = np.concatenate(
            [_real_gradient(gi, lay) for gi, lay in zip(g, self.layouts, strict=True)], axis=1
        )
        grad, hess = self.collapse.gradient(grad), self.collapse.hessian(H)
        if self.n_g:
            s = 1.0 / np.sqrt(lev)
            grad[:, self.n_d :] *= s[:, None]
            hess[:, self.n_d :, :] *= s[:, None, None]
            hess[:, :, self.n_d :] *= s[:, None, None]
        return grad, hess


class _Basis:
    """The scalings as dense matrices, with the barrier terms of D > 0 and |G| bounded."""

    def __init__(self, scalings: Scalings) -> None:
        self.scalings = scalings
        self.D = scalings.dense_d()
        self.G = scalings.dense_g()
        self.n_d, self.n_g = scalings.n_d, scalings.n_g
        self.trace = np.concatenate([scalings.trace_d, np.zeros(self.n_g)])
        # each block's D parameters and their basis restricted to its slots
        self.blocks = [
            (blk.size, (ds.start, ds.stop), self.D[ds][:, blk.slots, blk.slots])
            for blk, ds, _ in scalings.blocks
        ]
        K, N = self.n_d + self.n_g, scalings.size
        # the entries' path where the dense one costs more (its products are K^2 N^2 per
        # matrix against about 20 K^2 for the gathers; LAPACK's overhead rules small ones)
        self.sparse = K * K * N * N > _SPARSE_ABOVE
        if self.sparse:
            self.log_det = _EntryTerms(self.D, self.G)
            self.positivity = _EntryTerms(self.D, self.G, plain=True)
            self.sparse = self.log_det.supported
        identity = np.eye(scalings.size, dtype=complex)[None]
        self.identity = np.concatenate(
            [scalings.d_coordinates(identity), np.zeros((1, self.n_g))], axis=1
        )[0]

    def positivity_terms(self, x: np.ndarray, radius2: np.ndarray) -> tuple[np.ndarray, ...]:
        """Gradient and Hessian of -log det D(x) - log(R - |x_G|^2), block by block."""
        S = x.shape[0]
        grad = np.zeros((S, self.n_d + self.n_g))
        hess = np.zeros((S, self.n_d + self.n_g, self.n_d + self.n_g))
        if self.sparse:
            # every block at once: D is block diagonal, and so is its inverse
            D = hermitian(_combine(x[:, : self.n_d], self.D))
            grad[:, : self.n_d], hess[:, : self.n_d, : self.n_d] = self.positivity.terms(
                hermitian(_inverse(D))
            )
        for size, (k0, k1), E in [] if self.sparse else self.blocks:
            if k1 - k0 == 1:
                # D = x E with E = I / sqrt(size): -log det = -size log x + const
                grad[:, k0] = -size / x[:, k0]
                hess[:, k0, k0] = size / x[:, k0] ** 2
            else:
                Db = np.einsum("sk,kij->sij", x[:, k0:k1], E)
                g, h = _log_det_terms(hermitian(Db), np.broadcast_to(E, (S, *E.shape)))
                grad[:, k0:k1] = g
                hess[:, k0:k1, k0:k1] = h
        if self.n_g:
            xg = x[:, self.n_d :]
            slack = radius2 - np.sum(xg**2, axis=1)
            grad[:, self.n_d :] = 2 * xg / slack[:, None]
            hess[:, self.n_d :, self.n_d :] = (
                2 * np.eye(self.n_g) / slack[:, None, None]
                + 4 * (xg[:, :, None] * xg[:, None, :]) / slack[:, None, None] ** 2
            )
        return grad, hess

    def matrices(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """D and G (S, N, N) for parameters x (S, n_d + n_g)."""
        return _combine(x[:, : self.n_d], self.D), _combine(x[:, self.n_d :], self.G)

    def lmi(self, M: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A = M^H D M + j (G M - M^H G) (Hermitian part) and D for parameters x."""
        D, G = self.matrices(x)
        MH = np.conj(np.swapaxes(M, -1, -2))
        return hermitian(MH @ D @ M + 1j * (G @ M - MH @ G)), D


def _dual_bound(M: np.ndarray, Z: np.ndarray, basis: _Basis) -> np.ndarray:
    """Lower bound on the optimum from the dual matrix W = Z^-1 at a centre (no G scalings).

    For W >= 0, if every block of M W M^H - gamma W (projected on the D scalings) is >= 0, then
    for every feasible D: 0 <= tr(W (lambda D - A)) = sum_b tr(D_b (lambda W - M W M^H)_bb)
    forces lambda >= gamma. With G scalings the G terms of tr(W A) need not vanish and this is
    only an estimate.
    """
    W = hermitian(_inverse(Z))
    MW = hermitian(M @ W @ np.conj(np.swapaxes(M, -1, -2)))
    gamma = np.full(M.shape[0], np.inf)
    with np.errstate(all="ignore"):
        for blk, _, _ in basis.scalings.blocks:
            B1 = MW[:, blk.slots, blk.slots]
            B2 = W[:, blk.slots, blk.slots]
            if blk.repeated and blk.size > 1:
                w, U = np.linalg.eigh(np.where(np.isfinite(B2), B2, 0))
                ok = w[:, 0] > 0
                T = U / np.sqrt(np.where(ok[:, None], w, 1.0))[:, None, :]
                C = hermitian(np.conj(np.swapaxes(T, 1, 2)) @ B1 @ T)
                g = np.where(ok, np.linalg.eigvalsh(np.where(np.isfinite(C), C, 0))[:, 0], -np.inf)
            else:
                g = np.real(np.trace(B1, axis1=1, axis2=2)) / np.maximum(
                    np.real(np.trace(B2, axis1=1, axis2=2)), _TINY
                )
            gamma = np.minimum(gamma, np.where(np.isfinite(g), g, -np.inf))
    return gamma


def minimise_by_centres(
    M: np.ndarray,
    scalings: Scalings,
    g0: np.ndarray,
    lower: np.ndarray,
    tol: float,
    max_iterations: int,
    recentre: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal D-G bound (on mu squared) for M (S, N, N), from D = I and G = ``g0``.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices, best balanced already (the start is D = I).
    scalings : Scalings
        The structure's D and G basis.
    g0 : ndarray, shape (S, n_g)
        Starting G parameters.
    lower : ndarray, shape (S,)
        A lower bound on mu for each matrix: an entry stops once its bound is within
        ``tol / 2`` of it, and a point whose bound falls below it (rounding) proves nothing.
    tol : float
        Relative accuracy.
    max_iterations : int
        Limit on the level updates.
    recentre : bool, optional
        Pose each level again in coordinates where the current D is I (default); without, the
        plain method of centres from the start's coordinates.

    Returns
    -------
    bound, D, G : ndarray, shapes (S,), (S, N, N), (S, N, N)
        The best bound on mu^2 reached (inf where none) and its scalings in M's coordinates.
    """
    basis = _Basis(scalings)
    S, N, _ = M.shape
    n_d = basis.n_d

    def derivatives(Mc: np.ndarray) -> np.ndarray:
        """dA/dx for A = M^H D M + j (G M - M^H G), shape (S, K, N, N)."""
        MH = np.conj(np.swapaxes(Mc, -1, -2))
        AD = MH[:, None] @ basis.D[None] @ Mc[:, None]
        AG = 1j * (basis.G[None] @ Mc[:, None] - MH[:, None] @ basis.G[None])
        return np.concatenate([AD, AG], axis=1)

    def bound_at(A_b: np.ndarray | None, Mi: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """The bound at parameters xi, from the derivatives A_b (dense) or from M (sparse)."""
        if A_b is None:
            return _max_generalised_eigenvalue(*basis.lmi(Mi, xi))
        A = hermitian(_combine(xi, A_b))
        return _max_generalised_eigenvalue(A, _combine(xi[:, :n_d], basis.D))

    def slack(A_b: np.ndarray | None, Mi: np.ndarray, xi: np.ndarray, lev: np.ndarray):
        """Z = lev D(x) - A(x), Hermitian."""
        if A_b is None:
            A, D = basis.lmi(Mi, xi)
            return hermitian(lev[:, None, None] * D - A)
        dZ = -A_b
        dZ[:, :n_d] += lev[:, None, None, None] * basis.D[None]
        return hermitian(_combine(xi, dZ))

    # the method is tuned for a bound of about 1 at the start: M / sqrt(bound) (G with it)
    x = np.tile(basis.identity, (S, 1))
    x[:, n_d:] = g0
    sparse = basis.sparse
    start = bound_at(None if sparse else derivatives(M), M, x)
    scale = np.sqrt(np.where(np.isfinite(start) & (start > 0), start, 1.0))
    Mc = M / scale[:, None, None]
    x[:, n_d:] /= scale[:, None]
    lower = lower / scale
    A_basis = None if sparse else derivatives(Mc)
    K = basis.n_d + basis.n_g
    best = bound_at(A_basis, Mc, x)
    best_D, best_G = basis.matrices(x)
    # T: the recentring so far (M's coordinates -> the current ones)
    T = np.broadcast_to(np.eye(N, dtype=complex), (S, N, N)).copy()
    level = 1.1 * best
    active = np.flatnonzero(np.isfinite(best) & (best > 0))
    radius2 = _G_RADIUS2 * np.maximum(1.0, np.sum(x[:, n_d:] ** 2, axis=1))
    kkt = np.zeros((S, K + 1, K + 1))
    kkt[:, :K, K] = kkt[:, K, :K] = basis.trace
    checkpoint = best.copy()
    for iteration in range(max_iterations):
        if active.size == 0:
            break
        xa, lev, Ma = x[active], level[active], Mc[active]
        Aa = None if sparse else A_basis[active]
        if not sparse:
            dZ = -Aa
            dZ[:, :n_d] += lev[:, None, None, None] * basis.D[None]
        todo = np.arange(len(active))
        for _newton in range(_NEWTON_STEPS):
            xt = xa[todo]
            if sparse:
                # Z = lev D(x) - A(x), and the terms from the entries of Z^-1, M Z^-1, ...
                Mt, lt = Ma[todo], lev[todo]
                W = hermitian(_inverse(slack(None, Mt, xt, lt)))
                grad, hess = basis.log_det.terms(W, Mt, lt)
            else:
                dZt = dZ[todo]
                Z = _combine(xt, dZt)  # lev D(x) - A(x), both linear in x
                grad, hess = _log_det_terms(hermitian(Z), dZt)
            grad *= _WEIGHT * N
            hess *= _WEIGHT * N
            g2, h2 = basis.positivity_terms(xt, radius2[active[todo]])
            grad += g2
            hess += h2
            system = kkt[: len(todo)]
            system[:, :K, :K] = hess
            rhs = np.concatenate([-grad, np.zeros((len(todo), 1))], axis=1)
            with np.errstate(all="ignore"):
                step = _solve(system, rhs)[:, :K]
                curvature = np.einsum("sk,skl,sl->s", step, hess, step)
            decrement = np.sqrt(np.maximum(np.where(np.isfinite(curvature), curvature, 0), 0))
            # damped Newton keeps a self-concordant barrier's iterate feasible; a Hessian
            # spoilt by rounding (the level too close to the bound) gives no step
            length = np.where(decrement > 0.25, 1.0 / (1.0 + decrement), 1.0)
            usable = (curvature > 0) & np.isfinite(curvature) & np.all(np.isfinite(step), axis=1)
            xa[todo] = np.where(usable[:, None], xt + length[:, None] * step, xt)
            todo = todo[usable & (decrement >= _CENTRING)]
            if todo.size == 0:
                break
        lam = bound_at(Aa, Ma, xa)
        # a bound below the lower bound on mu is rounding in the recentred coordinates (they
        # can span many decades): that point proves nothing, and the entry stops there
        lost = ~np.isfinite(lam) | ((lower[active] > 0) & (lam < lower[active] ** 2 * (1 - 1e-9)))
        Ta = T[active]
        TaH = np.conj(np.swapaxes(Ta, -1, -2))
        Dn, Gn = basis.matrices(xa)
        improved = ~lost & (lam < best[active])
        best[active] = np.where(improved, lam, best[active])
        keep = active[improved]
        best_D[keep] = (TaH @ Dn @ Ta)[improved]
        best_G[keep] = (TaH @ Gn @ Ta)[improved]
        if basis.n_g == 0:
            dual = _dual_bound(Ma, slack(Aa, Ma, xa, lev), basis)
            proved = best[active] - dual <= tol * np.abs(best[active])
        else:
            proved = np.zeros(len(active), dtype=bool)
        with np.errstate(invalid="ignore"):
            level[active] = np.where(lost, lev, lam + _THETA * (lev - lam))
        bound = np.sqrt(np.maximum(best[active], 0))
        done = (
            proved
            | (lev - lam <= 1e-10 * np.abs(lam))
            | (lam <= 0)
            | lost
            | (bound - lower[active] <= 0.5 * tol * bound)
        )
        if iteration % _STALL_ITERATIONS == _STALL_ITERATIONS - 1:
            done |= checkpoint[active] - best[active] <= 0.1 * tol * np.abs(best[active])
            checkpoint[active] = best[active]
        go = ~done
        active, Dn, Gn, Ta = active[go], Dn[go], Gn[go], Ta[go]
        if not active.size:
            break
        if not recentre:
            continue
        # recentre: the next level is posed where the current D is I
        Dn = np.where(np.isfinite(Dn), Dn, 0)
        w, U = np.linalg.eigh(hermitian(Dn))
        sane = (w[:, 0] > 1e-13 * w[:, -1]) & np.all(np.isfinite(Gn), axis=(1, 2))
        x[active[~sane]] = xa[go][~sane]
        active_r, U, w, Gn, Ta = active[sane], U[sane], w[sane], Gn[sane], Ta[sane]
        UH = np.conj(np.swapaxes(U, -1, -2))
        R = (U * np.sqrt(w)[:, None, :]) @ UH
        Rinv = (U / np.sqrt(w)[:, None, :]) @ UH
        Mc[active_r] = R @ Mc[active_r] @ Rinv
        T[active_r] = R @ Ta
        x[active_r] = basis.identity
        if basis.n_g:
            x[active_r, n_d:] = scalings.g_coordinates(hermitian(Rinv @ Gn @ Rinv))
            # the bound on G moves with the coordinates
            radius2[active_r] = _G_RADIUS2 * np.maximum(1.0, np.sum(x[active_r, n_d:] ** 2, axis=1))
        if not sparse:
            A_basis[active_r] = derivatives(Mc[active_r])
    return best * scale**2, best_D, best_G * scale[:, None, None]
