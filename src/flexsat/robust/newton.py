"""Newton's method on the D-G upper bound of mu, for any block structure, vectorised over a stack.

For scalings D > 0 and G of a structure (:class:`flexsat.robust.scalings.Scalings`) the bound is

    lambda(D, G) = lambda_max(M^H D M + j (G M - M^H G), D).

Its sublevel sets are convex (A - t D <= 0 is an LMI in (D, G) for each t), so a point where
lambda is differentiable and stationary is the global minimum: the top eigenvector v gives the
dual matrix v v^H of weak duality. Where the optimum is a kink (the top eigenvalues meet, as they
often do with real blocks) a multiplier Y >= 0 on the top cluster plays that part.

Balanced coordinates. With D = L^H L (L block diagonal, commuting with the structure) the
pencil's eigenvalues are those of the Hermitian

    C = Mh^H Mh + j (Gh Mh - Mh^H Gh),   Mh = L M L^-1,   Gh = L^-H G L^-1.

Every step is taken about the current point, in local coordinates x (D) and y (G):
D(x) = L^H exp(X) L and G(y) = L^H (Gh + Y) L with X = sum x_k E_k, Y = sum y_l F_l. The point is
always x = y = 0, D stays positive definite whatever the step, the derivatives are those of the
balanced matrix (moderate even where D spans many decades) and the step's factor exp(X / 2)
updates L. The first D parameter is held (the bound does not change when D and G are scaled
together).

- :func:`minimise_bound`: Newton steps in a trust region on lambda where its top eigenvalue is
  simple (second-order perturbation theory of the pencil gives the gradient and Hessian), with
  the step extended while the bound keeps falling faster than its model predicts (an optimum at
  D -> 0 or G -> infinity, which the bound approaches only in the limit); or, with
  ``smoothing`` s, on the smoothed bound s log sum exp(lambda_i / s), smooth at a kink of any
  multiplicity (the caller shrinks s stage by stage: a continuation towards the kink).

Every value is accompanied by a bound on its rounding error (``err``): a point is accepted on
value + err, so the iteration cannot walk into scalings too extreme to certify. Nothing here knows
about spacecraft.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.robust.scalings import Scalings, hermitian, vector_norm

__all__ = [
    "Eigen",
    "Frame",
    "NewtonResult",
    "Terms",
    "balanced",
    "d_floors",
    "derivative_forms",
    "evaluate",
    "floor_steps",
    "frame_from",
    "gram",
    "minimise_bound",
    "moved",
    "pair_combination",
    "relative_d",
    "second_order",
    "top_pair",
]

_TINY = 1e-300
_EPS = np.finfo(float).eps
# the largest step in a log-scaling coordinate per iteration (extensions included), and the
# largest spread of the scalings' square roots
_LOG_STEP = 5.0
_LOG_REACH = 40.0
_SPREAD = 1e100
# the smallest eigenvalue of D equilibrated by its diagonal, below which D cannot be formed
# accurately enough to certify a bound
_DENSE = 1e-8
# the floors of D parameters relative to the largest (real blocks, others; see d_floors)
_D_FLOOR = 1e-8
_D_FLOOR_FREE = 1e-24
# a bound on mu^2 below this, for matrices of unit Frobenius norm (mu <= 1e-12 ||M||), is as
# good as zero: the iteration stops there
_NEGLIGIBLE = 1e-24
# trust region (in Jacobi-scaled coordinates, where a unit step changes the objective by about
# a half): the first radius relative to sqrt(2 |objective|), the acceptance threshold on the
# ratio of actual to predicted decrease, and the ratios that shrink or grow the radius
_RADIUS = 0.5
_ACCEPT = 0.1
_SHRINK = 0.25
_GROW = 0.75
# a kept step whose decrease beats its model's by this factor is tried doubled (an optimum
# approached only in the limit, or at the end of a curved valley), at most this many times
_EXTEND = 1.1
_EXTENSIONS = 6
# a D parameter below this relative to the largest, which Newton's step would raise by more
# than a factor e^_PLATEAU_STEP: the bound is flat there (it tends to a limit as that D -> 0,
# its derivatives in log D vanish with D) and a small decrement proves nothing
_PLATEAU = 1e-3
_PLATEAU_STEP = 0.5
# minimise_bound(creep=): a row creeps where its Newton decrement fell by less than a factor
# _CREEP_FALL over the last _CREEP_SPAN iterations
_CREEP_SPAN = 4
_CREEP_FALL = 10.0


@dataclass(frozen=True)
class Frame:
    """A point (D, G) in balanced form, for every matrix of a stack of S.

    Attributes
    ----------
    L, Linv : ndarray, shape (S, N) or (S, N, N)
        D = L^H L and its inverse factor (vectors of the diagonal when the scalings are).
    Gh : ndarray, shape (S, N) or (S, N, N)
        L^-H G L^-1 (real diagonal, or Hermitian).
    """

    L: np.ndarray
    Linv: np.ndarray
    Gh: np.ndarray

    def take(self, rows: np.ndarray) -> Frame:
        """The frame of some rows.

        Parameters
        ----------
        rows : ndarray of int or bool, shape (S',) or (S,)
            The rows of the stack to keep (indices, or a mask over the S rows).

        Returns
        -------
        Frame
            Those rows' L, Linv and Gh (copies: NumPy fancy indexing).
        """
        return Frame(self.L[rows], self.Linv[rows], self.Gh[rows])

    def put(self, rows: np.ndarray, other: Frame) -> None:
        """Overwrite some rows with another frame's (in place).

        Parameters
        ----------
        rows : ndarray of int or bool, shape (S',) or (S,)
            The rows of this frame to overwrite (indices, or a mask over its S rows).
        other : Frame
            The frame written there, one row per selected row (the same layout, diagonal or
            dense).
        """
        self.L[rows], self.Linv[rows], self.Gh[rows] = other.L, other.Linv, other.Gh

    def copy(self) -> Frame:
        """A frame with copies of L, Linv and Gh (``put`` on it leaves this one alone)."""
        return Frame(self.L.copy(), self.Linv.copy(), self.Gh.copy())

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """D = L^H L and G = L^H Gh L, shape (S, N, N) each."""
        if self.L.ndim == 2:
            return _diag(np.abs(self.L) ** 2), _diag(self.Gh * np.abs(self.L) ** 2)
        LH = np.conj(np.swapaxes(self.L, -1, -2))
        return LH @ self.L, LH @ self.Gh @ self.L


def _diag(v: np.ndarray) -> np.ndarray:
    out = np.zeros((*v.shape, v.shape[-1]), complex)
    idx = np.arange(v.shape[-1])
    out[..., idx, idx] = v
    return out


def frame_from(D: np.ndarray, G: np.ndarray, scalings: Scalings) -> Frame:
    """The balanced frame of scalings D > 0 and G (S, N, N) of the structure.

    Rows whose D is not positive definite get the frame of D = I, G = 0.

    Parameters
    ----------
    D : ndarray, shape (S, N, N)
        Hermitian positive definite scalings commuting with the structure (square layout);
        only the diagonal is read when the scalings are diagonal. D is symmetrised (its
        Hermitian part is used) and factored as D = L^H L with L = D^(1/2).
    G : ndarray, shape (S, N, N)
        Hermitian scalings of the real blocks (zero elsewhere); only the real diagonal is read
        when the scalings are diagonal.
    scalings : Scalings
        The structure's D and G basis; ``scalings.diagonal`` chooses vector or matrix frames.

    Returns
    -------
    Frame
        L, Linv = L^-1 and Gh = L^-H G L^-1 of every row.
    """
    if scalings.diagonal:
        d = np.real(np.einsum("snn->sn", D))
        g = np.real(np.einsum("snn->sn", G))
        bad = ~((d > 0) & np.isfinite(d) & np.isfinite(g)).all(axis=1)
        d[bad], g[bad] = 1.0, 0.0
        s = np.sqrt(d)
        return Frame(s, 1.0 / s, g / d)
    D = hermitian(D)
    ok = np.isfinite(D).all(axis=(1, 2)) & np.isfinite(G).all(axis=(1, 2))
    D[~ok], G[~ok] = np.eye(D.shape[-1]), 0
    w, U = np.linalg.eigh(D)
    bad = w[:, 0] <= 1e-300
    w[bad], U[bad] = 1.0, np.eye(D.shape[-1])
    G[bad] = 0
    UH = np.conj(np.swapaxes(U, -1, -2))
    L = (U * np.sqrt(w)[:, None, :]) @ UH
    Linv = (U / np.sqrt(w)[:, None, :]) @ UH
    Gh = Linv @ G @ Linv
    return Frame(L, Linv, hermitian(Gh))


def balanced(M: np.ndarray, frame: Frame) -> np.ndarray:
    """Mh = L M L^-1, shape (S, N, N).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices (square layout, :meth:`BlockStructure.pad`).
    frame : Frame
        The point (D, G) whose factor L balances M (vectors of the diagonal or matrices).

    Returns
    -------
    ndarray, complex, shape (S, N, N)
    """
    if frame.L.ndim == 2:
        return frame.L[:, :, None] * M * frame.Linv[:, None, :]
    return frame.L @ M @ frame.Linv


def _step_factor(scalings: Scalings, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp(X / 2) and its inverse for X = sum_k x_k E_k, x (S, n_d)."""
    if scalings.diagonal:
        half = 0.5 * scalings.block_diagonal(x)
        return np.exp(half), np.exp(-half)
    X = scalings.d_matrix(x)
    w, U = np.linalg.eigh(hermitian(X))
    UH = np.conj(np.swapaxes(U, -1, -2))
    return (U * np.exp(0.5 * w)[:, None, :]) @ UH, (U * np.exp(-0.5 * w)[:, None, :]) @ UH


def moved(frame: Frame, scalings: Scalings, x: np.ndarray, y: np.ndarray) -> tuple[Frame, ...]:
    """The frame after a step (x, y) in local coordinates, and the step's factor exp(X / 2).

    Parameters
    ----------
    frame : Frame
        The current point, the origin of the local coordinates.
    scalings : Scalings
        The structure's D and G basis (E_k, F_l).
    x : ndarray, shape (S, n_d)
        Step in the D parameters: D(x) = L^H exp(X) L with X = sum_k x_k E_k.
    y : ndarray, shape (S, n_g)
        Step in the G parameters: G(y) = L^H (Gh + Y) L with Y = sum_l y_l F_l.

    Returns
    -------
    frame : Frame
        The new point, with L rescaled so that its largest entry is 1 (D and G scale
        together, so the bound does not change).
    E : ndarray, shape (S, N) or (S, N, N)
        The step's factor exp(X / 2) (a vector of the diagonal for diagonal scalings).
    """
    E, Einv = _step_factor(scalings, x)
    with np.errstate(all="ignore"):
        if scalings.diagonal:
            gh = frame.Gh + scalings.g_diagonal(y)
            L, Linv, Gh = E * frame.L, frame.Linv * Einv, gh * Einv**2
        else:
            Gh = Einv @ (frame.Gh + scalings.g_matrix(y)) @ Einv
            Gh = hermitian(Gh)
            L, Linv = E @ frame.L, frame.Linv @ Einv
        # L is defined up to a factor (D and G scale together, Mh and Gh do not change): keep
        # its largest entry 1, so that scalings spanning many decades neither overflow nor
        # underflow
        axes = (1,) if L.ndim == 2 else (1, 2)
        size = np.abs(L).max(axis=axes)
        size = np.where(np.isfinite(size) & (size > 0), size, 1.0)
        shape = (-1, 1) if L.ndim == 2 else (-1, 1, 1)
        L, Linv = L / size.reshape(shape), Linv * size.reshape(shape)
    return Frame(L, Linv, Gh), E


def d_floors(scalings: Scalings) -> np.ndarray:
    """The least value of each D parameter relative to the largest, (n_d,), for diagonal
    scalings: where the optimum lies at D -> 0 on a block the bound falls as c D there, and is
    within about that fraction of it at the floor. ``_D_FLOOR`` on real blocks (their G part
    grows as G / D in balanced coordinates, and with it the rounding of the bound: below about
    1e-8 it costs more than it gains), ``_D_FLOOR_FREE`` elsewhere (optimal scalings of unlike
    channels can span many decades).

    Parameters
    ----------
    scalings : Scalings
        The structure's D and G basis (``d_real`` tells which D parameters are real blocks').

    Returns
    -------
    ndarray, shape (n_d,)
    """
    return np.where(scalings.d_real, _D_FLOOR, _D_FLOOR_FREE)


def relative_d(frame: Frame, scalings: Scalings) -> np.ndarray:
    """D's value on each parameter relative to its largest, (S, n_d) (diagonal scalings).

    Parameters
    ----------
    frame : Frame
        The point; diagonal, so that D's value at a slot is |L|^2 there.
    scalings : Scalings
        The structure's diagonal D and G basis (``d_slot``: a slot of each D parameter).

    Returns
    -------
    ndarray, shape (S, n_d)
        In (0, 1], 1 at the largest parameter of each row.
    """
    d = np.abs(frame.L[:, scalings.d_slot]) ** 2
    return d / np.maximum(d.max(axis=1, keepdims=True), _TINY)


def floor_steps(frame: Frame, scalings: Scalings, floors: np.ndarray) -> np.ndarray:
    """The least step of each D parameter (S, n_d) that keeps it at or above its floor (0 for
    the held first parameter and for those below it already).

    Parameters
    ----------
    frame : Frame
        The current point (diagonal scalings).
    scalings : Scalings
        The structure's diagonal D and G basis (``d_unit``: how a unit step scales each
        parameter).
    floors : ndarray, shape (n_d,)
        The least value of each D parameter relative to the largest (:func:`d_floors`).

    Returns
    -------
    ndarray, shape (S, n_d)
        Non-positive lower limits on the local step x (-inf for the held first parameter).
    """
    with np.errstate(divide="ignore"):
        down = np.log(floors / np.maximum(relative_d(frame, scalings), _TINY)) / scalings.d_unit
    down[:, 0] = -np.inf
    return np.minimum(down, 0.0)


@dataclass(frozen=True)
class Eigen:
    """The balanced matrix's eigen-decomposition at a frame, for some rows.

    Attributes
    ----------
    lam : ndarray, shape (S, N)
        Eigenvalues, ascending (inf where C is not finite).
    V : ndarray, shape (S, N, N)
        Orthonormal eigenvectors of C (balanced coordinates).
    W : ndarray, shape (S, N, N)
        Mh V.
    err : ndarray, shape (S,)
        Bound on the rounding error of the eigenvalues (and of forming C).
    """

    lam: np.ndarray
    V: np.ndarray
    W: np.ndarray
    err: np.ndarray

    @property
    def top(self) -> np.ndarray:
        return self.lam[:, -1]

    def take(self, rows: np.ndarray) -> Eigen:
        """The decomposition of some rows.

        Parameters
        ----------
        rows : ndarray of int or bool, shape (S',) or (S,)
            The rows of the stack to keep (indices, or a mask over the S rows).

        Returns
        -------
        Eigen
            Those rows' lam, V, W and err (copies: NumPy fancy indexing).
        """
        return Eigen(self.lam[rows], self.V[rows], self.W[rows], self.err[rows])

    def put(self, rows: np.ndarray, other: Eigen) -> None:
        """Overwrite some rows with another decomposition's (in place).

        Parameters
        ----------
        rows : ndarray of int or bool, shape (S',) or (S,)
            The rows of this decomposition to overwrite (indices, or a mask over its S rows).
        other : Eigen
            The decomposition written there, one row per selected row.
        """
        self.lam[rows], self.V[rows], self.W[rows], self.err[rows] = (
            other.lam,
            other.V,
            other.W,
            other.err,
        )

    @property
    def certified(self) -> np.ndarray:
        """The largest eigenvalue plus its rounding allowance (a bound on mu^2)."""
        return self.lam[:, -1] + self.err


def evaluate(M: np.ndarray, frame: Frame) -> Eigen:
    """Eigen-decomposition of the balanced bound matrix C at ``frame``, for M (S, N, N).

    C = Mh^H Mh + j (Gh Mh - Mh^H Gh) with Mh = L M L^-1: its eigenvalues are those of the
    pencil (M^H D M + j (G M - M^H G), D).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices (square layout).
    frame : Frame
        The point (D, G) in balanced form.

    Returns
    -------
    Eigen
        Eigenvalues inf (and err inf) on rows where C is not finite or the scalings are too
        extreme to certify a bound.
    """
    Mh = balanced(M, frame)
    X = 1j * (frame.Gh[:, :, None] * Mh if frame.Gh.ndim == 2 else frame.Gh @ Mh)
    C = np.conj(np.swapaxes(Mh, -1, -2)) @ Mh + X + np.conj(np.swapaxes(X, -1, -2))
    N = M.shape[-1]
    with np.errstate(all="ignore"):
        err = 8 * N * _EPS * ((np.abs(Mh) ** 2).sum(axis=(1, 2)) + 2 * vector_norm(X, (1, 2)))
    # scalings spanning more than _SPREAD (L at most 1, so L^-1 tells) certify nothing reliably
    # once D = L^H L is formed; and D's every entry has its own exponent, so what is lost when it
    # is formed is the accuracy of the small eigenvalues of D equilibrated by its diagonal
    dense = frame.Linv.ndim == 3
    spread = np.abs(frame.Linv).max(axis=(1, 2) if dense else (1,))
    broken = ~(np.isfinite(C).all(axis=(1, 2)) & np.isfinite(err) & (spread < _SPREAD))
    if dense:
        D = np.conj(np.swapaxes(frame.L, -1, -2)) @ frame.L
        d = np.sqrt(np.maximum(np.real(np.einsum("sii->si", D)), _TINY))
        De = D / d[:, :, None] / d[:, None, :]
        De[broken] = np.eye(N)
        broken |= np.linalg.eigvalsh(hermitian(De))[:, 0] < _DENSE

    C[broken] = 0
    lam, V = np.linalg.eigh(C)
    lam[broken] = np.inf
    err[broken] = np.inf
    return Eigen(lam, V, Mh @ V, err)


def derivative_forms(
    eig: Eigen, scalings: Scalings, cols: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """alpha[k, i, q] = v_i^H dA/dx_k v_q and beta[k, i, q] = v_i^H dD/dx_k v_q for every
    eigenvector i and the eigenvectors q in ``cols``, local coordinates: (S, K, N, Q) each.

    A = M^H D M + j (G M - M^H G); the K = n_d + n_g coordinates are the D parameters x, then
    the G parameters y (beta is zero on those: D does not depend on G).

    Parameters
    ----------
    eig : Eigen
        The decomposition at the current point (:func:`evaluate`).
    scalings : Scalings
        The structure's D and G basis.
    cols : ndarray of int, shape (Q,)
        Indices of the eigenvectors q (columns of ``eig.V``; ascending order, so N - 1 is the
        top one).

    Returns
    -------
    alpha, beta : ndarray, complex, shape (S, K, N, Q)
    """
    V, W = eig.V, eig.W
    Vc, Wc = V[:, :, cols], W[:, :, cols]
    alpha_d = scalings.d_forms(W, Wc)
    beta_d = scalings.d_forms(V, Vc)
    alpha_g = 1j * (scalings.g_forms(V, Wc) - scalings.g_forms(W, Vc))
    alpha = np.concatenate([alpha_d, alpha_g], axis=1)
    beta = np.concatenate([beta_d, np.zeros_like(alpha_g)], axis=1)
    return alpha, beta


def second_order(eig: Eigen, scalings: Scalings, cols: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Hessian (S, n_d, n_d) of tr(Y V_c^H (A - l D) V_c) from the curvature of exp(X), l the
    cluster's mean: Re sum_pq Y_qp ((E_k w_p)^H (E_l w_q) - l (E_k v_p)^H (E_l v_q)).

    Parameters
    ----------
    eig : Eigen
        The decomposition at the current point (:func:`evaluate`).
    scalings : Scalings
        The structure's D and G basis.
    cols : ndarray of int, shape (Q,)
        The eigenvectors of the cluster (columns of ``eig.V``).
    Y : ndarray, shape (S, Q, Q)
        Hermitian multiplier on the cluster (Y >= 0; for a simple top eigenvalue the 1 x 1
        matrix [[1]]).

    Returns
    -------
    ndarray, shape (S, n_d, n_d)
        Real symmetric.
    """
    level = np.mean(eig.lam[:, cols], axis=1)
    Xw = scalings.d_apply(eig.W[:, :, cols])  # (S, n_d, N, Q)
    Xv = scalings.d_apply(eig.V[:, :, cols])
    # sum_apq conj(X_kap) X_laq Y_qp as one batched product: (X Y^H) against X
    YH = np.conj(np.swapaxes(Y, 1, 2))[:, None]
    H = gram(Xw @ YH, Xw)
    H -= level[:, None, None] * gram(Xv @ YH, Xv)
    H = np.real(H)
    return 0.5 * (H + np.swapaxes(H, 1, 2))


def gram(X: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """sum over the trailing axes of conj(X_k...) Z_l... for X, Z (S, K, ...): (S, K, L), one
    batched matrix product (einsum with three operands is many times slower).

    Parameters
    ----------
    X : ndarray, shape (S, K, ...)
        K arrays per row, conjugated.
    Z : ndarray, shape (S, L, ...)
        L arrays per row, of the same trailing shape as X's.

    Returns
    -------
    ndarray, shape (S, K, L)
        The Gram matrices <X_k, Z_l> of every row.
    """
    S, K = X.shape[:2]
    return np.conj(X.reshape(S, K, -1)) @ Z.reshape(S, Z.shape[1], -1).swapaxes(1, 2)


def _smooth_terms(eig: Eigen, scalings: Scalings) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (S, K) and Hessian (S, K, K) of lambda_max in local coordinates (simple top)."""
    N = eig.lam.shape[1]
    top = eig.top
    alpha, beta = derivative_forms(eig, scalings, np.array([N - 1]))
    p = alpha[:, :, :, 0] - top[:, None, None] * beta[:, :, :, 0]  # (S, K, N)
    grad = np.real(p[:, :, -1])
    b = np.real(beta[:, :, -1, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse_gap = 1.0 / (top[:, None] - eig.lam[:, :-1])
        q = p[:, :, :-1]
        hess = 2 * np.real((np.conj(q) * inverse_gap[:, None, :]) @ np.swapaxes(q, 1, 2))
    hess -= grad[:, :, None] * b[:, None, :] + b[:, :, None] * grad[:, None, :]
    n_d = scalings.n_d
    hess[:, :n_d, :n_d] += second_order(eig, scalings, np.array([N - 1]), np.ones((len(top), 1, 1)))
    return grad, hess


def _smoothed_value(lam: np.ndarray, smoothing: np.ndarray) -> np.ndarray:
    """s log sum_i exp(lambda_i / s) for eigenvalues (S, N), s = ``smoothing`` (S,)."""
    top = lam[:, -1]
    with np.errstate(all="ignore"):
        u = (lam - top[:, None]) / smoothing[:, None]
        return top + smoothing * np.log(np.sum(np.exp(u), axis=1))


def _smoothed_terms(
    eig: Eigen, scalings: Scalings, smoothing: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, gradient (S, K) and Hessian (S, K, K) in local coordinates of the smoothed bound

        f = s log sum_i exp(lambda_i / s)   (lambda_max <= f <= lambda_max + s log N),

    s = ``smoothing`` (S,). f is a spectral function of C~ = B^-1/2 A B^-1/2 (the pencil in local
    coordinates); with F(X) = s log tr exp(X / s), the Hessian is tr(grad F d2C~) +
    d2F[dC~, dC~], d2F[X, Y] = sum_ij Gamma_ij Re(X_ij conj Y_ij) - (sum_i w_i X_ii)(sum_i w_i
    Y_ii) / s with the softmax weights w and their divided differences Gamma. Only the
    eigenvalues whose weight is not negligible enter.
    """
    lam = eig.lam
    top = lam[:, -1]
    with np.errstate(all="ignore"):
        u = (lam - top[:, None]) / smoothing[:, None]
    broken = ~np.all(np.isfinite(u), axis=1)
    u[broken] = -np.inf
    u[broken, -1] = 0.0
    weights = np.exp(u)
    total = np.sum(weights, axis=1)
    value = np.where(broken, np.inf, top + smoothing * np.log(total))
    weights /= total[:, None]
    # the eigenvalues that carry weight, per row: the rows are taken in groups of the same
    # count, so that a row's terms do not depend on the other rows of the stack
    counts = np.maximum(1, np.sum(weights > 1e-14, axis=1))
    if counts.size == 0 or np.all(counts == counts[0]):
        count = int(counts[0]) if counts.size else 1
        grad, hess = _smoothed_derivatives(eig, scalings, smoothing, weights, count)
        return value, grad, hess
    grad = np.zeros((len(top), scalings.n_d + scalings.n_g))
    hess = np.zeros((len(top), grad.shape[1], grad.shape[1]))
    for count in np.unique(counts):
        rows = np.flatnonzero(counts == count)
        grad[rows], hess[rows] = _smoothed_derivatives(
            eig.take(rows), scalings, smoothing[rows], weights[rows], int(count)
        )
    return value, grad, hess


def _smoothed_derivatives(
    eig: Eigen, scalings: Scalings, smoothing: np.ndarray, weights: np.ndarray, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Gradient and Hessian of :func:`_smoothed_terms` with the softmax ``weights`` (S, N) of
    the top ``count`` eigenvalues (the others negligible)."""
    lam = eig.lam
    N = lam.shape[1]
    cols = np.arange(N - count, N)
    w = weights[:, cols]  # (S, P)
    lc = lam[:, cols]
    alpha, beta = derivative_forms(eig, scalings, cols)  # [k, j, i]: v_j^H A_k v_i, i in cols
    Ct = alpha - 0.5 * beta * (lam[:, None, :, None] + lc[:, None, None, :])
    diag = np.real(Ct[:, :, cols, np.arange(count)])  # (S, K, P): d lambda_i / dx_k
    grad = np.einsum("skp,sp->sk", diag, w)
    # divided differences of the weights, Gamma[j, i] = (w_j - w_i) / (lambda_j - lambda_i),
    # counted twice for j outside the columns (the pair (i, j) is then not visited again)
    wj = weights[:, :, None]
    wi = w[:, None, :]
    gap = lam[:, :, None] - lc[:, None, :]
    with np.errstate(all="ignore"):
        x = np.abs(gap) / smoothing[:, None, None]
        big = np.maximum(wj, wi)
        ratio = np.where(x > 1e-12, -np.expm1(-x) / np.where(x > 1e-12, x, 1.0), 1.0)
        Gamma = big * ratio / smoothing[:, None, None]
    twice = np.ones((N, count))
    twice[: N - count] = 2.0
    Gamma = Gamma * twice
    H = np.real(gram(Ct * Gamma[:, None], Ct))
    H -= grad[:, :, None] * grad[:, None, :] / smoothing[:, None, None]
    n_d = scalings.n_d
    # tr(grad F d2C~): the terms of B^-1/2 A B^-1/2 quadratic in the step (products over the
    # whole of beta, zero on the G parameters as it is: the same rounding as products over its
    # D rows would not have, BLAS's order of summation depending on the shapes)
    X = np.real(gram(beta * w[:, None, None, :], alpha))
    H -= X + np.swapaxes(X, 1, 2)  # Re(X + X^T), with half the additions
    factor = w[:, None, :] * (1.5 * lc[:, None, :] + 0.5 * lam[:, :, None])
    H += np.real(gram(beta * factor[:, None], beta))
    # and the curvature of exp(X) in the D parameters
    Xw = scalings.d_apply(eig.W[:, :, cols])
    Xv = scalings.d_apply(eig.V[:, :, cols])
    extra = gram(Xw * w[:, None, None, :], Xw)
    extra -= gram(Xv * (w * lc)[:, None, None, :], Xv)
    H[:, :n_d, :n_d] += np.real(extra)
    return grad, 0.5 * (H + np.swapaxes(H, 1, 2))


def _curvatures(eigenvalues: np.ndarray) -> np.ndarray:
    """|eigenvalues| of the Hessian (saddle-free Newton), kept off zero: a direction of no
    curvature gets a long but finite step, which the acceptance test then judges."""
    size = np.abs(eigenvalues)
    return np.maximum(size, 1e-12 * size.max(axis=-1, keepdims=True) + _TINY)


def _on_plateau(
    relative: np.ndarray,
    small: np.ndarray,
    scalings: Scalings,
    U: np.ndarray,
    Ug: np.ndarray,
    curv: np.ndarray,
    units: np.ndarray,
) -> np.ndarray:
    """Rows (S,) where a D parameter marked ``small`` (S x n_d; ``relative`` its value relative
    to the largest, :func:`relative_d`) would rise, relative to the largest, by more than a
    factor exp(``_PLATEAU_STEP``) under the Newton step (saddle-free, no trust region; U, Ug,
    curv and units as in :func:`minimise_bound`): the flat limit of the bound as that D -> 0,
    where its derivatives in log D vanish with D, not an optimum."""
    step = -np.einsum("sij,sj->si", U, Ug / curv) / units
    x, _ = _split(step, scalings.n_d)
    with np.errstate(all="ignore"):
        log_d = np.log(np.maximum(relative, _TINY))
        log_new = log_d + scalings.d_unit * x
        rise = log_new - log_new.max(axis=1, keepdims=True) - log_d
    return (small & (rise > _PLATEAU_STEP)).any(axis=1)


def _split(step: np.ndarray, n_d: int) -> tuple[np.ndarray, np.ndarray]:
    """A reduced step (S, K - 1) (the first D parameter held) as (x, y)."""
    x = np.concatenate([np.zeros((len(step), 1)), step[:, : n_d - 1]], axis=1)
    return x, step[:, n_d - 1 :]


def _separation(lam: np.ndarray) -> np.ndarray:
    """Relative gap between the top two eigenvalues."""
    if lam.shape[1] < 2:
        return np.full(len(lam), np.inf)
    return (lam[:, -1] - lam[:, -2]) / np.maximum(np.abs(lam[:, -1]), _TINY)


@dataclass(frozen=True)
class Terms:
    """:func:`minimise_bound`'s reduced derivatives of its objective at a point, for some rows:
    a pure function of the point, its decomposition and the smoothing, handed from one call to
    the next where those do not change (a continuation's retry at the same smoothing).

    Attributes
    ----------
    grad : ndarray, shape (S, K - 1)
        Gradient in Jacobi-scaled coordinates (the first D parameter held).
    curv : ndarray, shape (S, K - 1)
        Curvatures: the absolute eigenvalues of the scaled Hessian, kept off zero.
    U : ndarray, shape (S, K - 1, K - 1)
        Its eigenvectors.
    ok : ndarray of bool, shape (S,)
        The derivatives are finite.
    units : ndarray, shape (S, K - 1)
        The Jacobi scaling of the coordinates.
    known : ndarray of bool, shape (S,)
        The rows whose terms hold (the others are formed again).
    """

    grad: np.ndarray
    curv: np.ndarray
    U: np.ndarray
    ok: np.ndarray
    units: np.ndarray
    known: np.ndarray

    def take(self, rows: np.ndarray, known: np.ndarray | None = None) -> Terms:
        """The terms of some rows (copies), with a new ``known`` mask if given.

        Parameters
        ----------
        rows : ndarray of int or bool
            The rows to keep.
        known : ndarray of bool, optional
            Which of the kept rows' terms hold (default: as they were).

        Returns
        -------
        Terms
        """
        k = self.known[rows] if known is None else np.asarray(known, dtype=bool)
        return Terms(
            self.grad[rows], self.curv[rows], self.U[rows], self.ok[rows], self.units[rows], k
        )


@dataclass(frozen=True)
class NewtonResult:
    """Where a solver stopped, for every matrix of the stack.

    Attributes
    ----------
    bound : ndarray, shape (S,)
        Certified lambda_max at the final point (largest eigenvalue plus rounding allowance):
        a bound on mu squared.
    frame : Frame
        The final point.
    converged : ndarray of bool, shape (S,)
        The optimality conditions hold to the tolerance (the Newton decrement of the
        objective).
    kink : ndarray of bool, shape (S,)
        Stopped because the top two eigenvalues met (relative separation below ``separation``).
    eig : Eigen
        The eigen-decomposition at the final point (:func:`evaluate`).
    terms : Terms or None
        The objective's reduced derivatives there (None for a single full block).
    """

    bound: np.ndarray
    frame: Frame
    converged: np.ndarray
    kink: np.ndarray
    eig: Eigen
    terms: Terms | None = None


def _trust_region_shift(curv: np.ndarray, Ug: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """The shift nu >= 0 that puts the step -(H + nu I)^-1 g on the trust region's boundary
    (zero when the Newton step lies inside), H = U diag(curv) U^T, Ug = U^T g, per row.

    Newton's method on 1 / |s(nu)| - 1 / radius, which is nearly linear in nu (Moré and
    Sorensen 1983), from nu = 0, on the rows whose Newton step lies outside, until |s| is
    within 0.1 % of the radius (the boundary needs no more accuracy than that).
    """
    nu = np.zeros(len(curv))
    with np.errstate(all="ignore"):
        rows = (((Ug / curv) ** 2).sum(axis=1) > radius**2).nonzero()[0]
        c, u2, r = curv[rows], Ug[rows] ** 2, radius[rows]
        x = np.zeros(rows.size)
        # the rows still iterating, by a mask (a row that stops keeps its x; the others'
        # arithmetic is row by row, the same as on a compacted array, and the 4-6 iterations
        # cost fewer calls without the compaction)
        going = np.ones(rows.size, dtype=bool)
        for _ in range(30):
            if not going.any():
                break
            d = c + x[:, None]
            norm = np.maximum(np.sqrt((u2 / d**2).sum(axis=1)), _TINY)
            slope = (u2 / d**3).sum(axis=1) / norm**3
            x = np.where(going, np.maximum(x + (1.0 / r - 1.0 / norm) / slope, 0.0), x)
            going &= np.abs(norm - r) > 1e-3 * r
        nu[rows] = x
    return np.where(np.isfinite(nu), nu, 0.0)


def minimise_bound(
    M: np.ndarray,
    scalings: Scalings,
    frame: Frame,
    tol: float,
    max_steps: int,
    separation: float | None = None,
    smoothing: np.ndarray | None = None,
    eig: Eigen | None = None,
    terms: Terms | None = None,
    flat_limits: bool = False,
    extensions: int = _EXTENSIONS,
    creep: int | None = None,
) -> NewtonResult:
    """Minimise lambda_max (or its smoothed version) over the scalings by damped Newton steps.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices (square layout).
    scalings : Scalings
        The structure's D and G basis.
    frame : Frame
        Starting point.
    tol : float or ndarray, shape (S,)
        A row stops when the Newton decrement is below ``tol`` times the objective.
    max_steps : int
        Iterations (each one eigen-decomposition of the active rows, more where a step is
        extended).
    separation : float, optional
        Stop rows whose top two eigenvalues are closer than ``separation`` times the top one
        (a kink, where the Hessian of lambda_max is meaningless).
    smoothing : ndarray, shape (S,), optional
        Minimise s log sum exp(lambda_i / s) instead, s = ``smoothing`` (:func:`_smoothed_terms`):
        smooth at kinks of any multiplicity, within s log N of lambda_max.
    eig : Eigen, optional
        :func:`evaluate` of ``M`` at ``frame`` when known (a previous result's ``eig``).
    terms : Terms, optional
        The objective's reduced derivatives at ``frame`` where known (``terms.known``): a
        previous result's ``terms`` for the same matrices, point and smoothing. The other rows'
        are formed here; the iteration is the same either way.
    flat_limits : bool, optional
        Diagonal scalings: a row is not done, though its decrement is small, while a D
        parameter below ``_PLATEAU`` of the largest (above its floor) would rise by more than a
        factor exp(``_PLATEAU_STEP``) under the Newton step and its steps are taken: the bound
        tends to a limit above the optimum as that D -> 0, its derivatives in log D vanishing
        with D (a start from a neighbour's point stopped there, 0.45 % above the optimum). For
        a result that is final (nothing after it that starts from it).
    extensions : int, optional
        The most times a kept step whose decrease beats its model's by ``_EXTEND`` is tried
        doubled again (each trial an eigen-decomposition of those rows; default
        ``_EXTENSIONS``, 0: none). For a start that later solves refine (a warm start's
        coarse solve), where the trials cost more than the few iterations they save.
    creep : int, optional
        From this iteration on, a row whose Newton decrement fell by less than a factor
        ``_CREEP_FALL`` over the last ``_CREEP_SPAN`` iterations stops there, not converged
        (an optimum approached along a curved valley, or a kink approached slowly: later
        stages that start from the point do better). None: rows go on to ``max_steps``.

    Returns
    -------
    NewtonResult
        ``bound`` is the certified lambda_max at the final point whatever the objective.
    """
    S = M.shape[0]
    n_d = scalings.n_d
    K = n_d + scalings.n_g
    eig = evaluate(M, frame) if eig is None else eig
    out = frame.copy()
    out_bound = eig.certified.copy()
    out_eig = Eigen(eig.lam.copy(), eig.V.copy(), eig.W.copy(), eig.err.copy())
    converged = np.zeros(S, dtype=bool)
    kink = np.zeros(S, dtype=bool)
    if K == 1:  # a single full block: D = I is all there is
        return NewtonResult(out_bound, out, np.isfinite(out_bound), kink, eig)
    level = np.ones(S) if smoothing is None else smoothing
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (S,)).copy()
    floors = d_floors(scalings) if scalings.diagonal else None

    def objective(e: Eigen, s: np.ndarray) -> np.ndarray:
        """The objective with its rounding allowance (inf where not finite)."""
        value = e.top if smoothing is None else _smoothed_value(e.lam, s)
        return np.where(np.isfinite(value), value + e.err, np.inf)

    def reduced(e: Eigen, s: np.ndarray, at: Frame) -> tuple[np.ndarray, ...]:
        """Reduced gradient, curvatures and eigenvectors of the Hessian, whether they are
        usable, and the units of the coordinates, at ``at``."""
        if smoothing is None:
            grad, hess = _smooth_terms(e, scalings)
            value = e.top
        else:
            value, grad, hess = _smoothed_terms(e, scalings, s)
        grad, hess = grad[:, 1:], hess[:, 1:, 1:]
        if floors is not None:
            # a D parameter at its floor that would fall further is an active bound: held
            held = (relative_d(at, scalings)[:, 1:] <= 2 * floors[1:]) & (grad[:, : n_d - 1] > 0)
            r, k = np.nonzero(held)
            grad[r, k] = 0.0
            hess[r, k, :], hess[r, :, k] = 0.0, 0.0
            hess[r, k, k] = 1.0
        ok = np.isfinite(value) & np.isfinite(hess).all(axis=(1, 2))
        ok &= np.isfinite(grad).all(axis=1)
        hess[~ok] = np.eye(K - 1)
        grad[~ok] = 0.0
        # Jacobi scaling: the coordinates' natural units differ by orders of magnitude (a G
        # parameter acts through the balanced matrix, a D parameter through its square)
        size = np.abs(np.einsum("sii->si", hess))
        units = np.sqrt(np.maximum(size, 1e-12 * size.max(axis=1, keepdims=True) + _TINY))
        curv, U = np.linalg.eigh(hess / units[:, :, None] / units[:, None, :])
        return grad / units, _curvatures(curv), U, ok, units

    def trial_at(
        rows: np.ndarray, factor: float, step: np.ndarray, at: Frame, Mr: np.ndarray, s: np.ndarray
    ) -> tuple[Frame, Eigen, np.ndarray]:
        """The point ``factor`` steps from ``at`` for some rows, its eigen-decomposition and
        objective (the derivatives only where the point is kept)."""
        x, y = _split(factor * step[rows], n_d)
        start = at.take(rows)
        if floors is not None:
            x = np.maximum(x, floor_steps(start, scalings, floors))
        moved_frame, _ = moved(start, scalings, x, y)
        e = evaluate(Mr[rows], moved_frame)
        return moved_frame, e, objective(e, s[rows])

    value = objective(eig, level)
    if terms is None or not np.any(terms.known):
        grad, curv, U, ok, units = reduced(eig, level, frame)
    else:
        grad, curv, U = terms.grad.copy(), terms.curv.copy(), terms.U.copy()
        ok, units = terms.ok.copy(), terms.units.copy()
        fresh = (~terms.known).nonzero()[0]
        if fresh.size:
            formed = reduced(eig.take(fresh), level[fresh], frame.take(fresh))
            grad[fresh], curv[fresh], U[fresh], ok[fresh], units[fresh] = formed
    # every row's are written where it finishes
    out_terms = Terms(*(np.empty_like(X) for X in (grad, curv, U, ok, units)), np.ones(S, bool))
    Ug = np.einsum("sji,sj->si", U, grad)
    sep = _separation(eig.lam) if smoothing is None else np.full(S, np.inf)
    cert = eig.certified.copy()
    noise = eig.err.copy()
    radius = _RADIUS * np.sqrt(2 * np.abs(value))
    index = np.arange(S)
    # whether each row's last step was taken (the first point counts as one)
    stepped = np.ones(S, dtype=bool)
    # each row's decrements of the last _CREEP_SPAN iterations (oldest first), for ``creep``
    history = np.full((S, _CREEP_SPAN), np.inf)
    current = frame.copy()
    now = out_eig.take(index)
    Ma = M
    for iteration in range(max_steps + 1):
        with np.errstate(divide="ignore", invalid="ignore"):
            decrement = (Ug**2 / curv).sum(axis=1)
        # done where the decrease left (about half the decrement) is below the tolerance, or
        # below a looser one and within the rounding of the bound itself (no step can then be
        # judged: an optimum approached as a block's D -> 0 stops there)
        near = decrement <= np.minimum(np.sqrt(tol) * np.abs(value), noise)
        done = (decrement <= tol * np.abs(value)) | near | (cert <= _NEGLIGIBLE)
        done &= ok
        stop = ~np.isfinite(value) | ~ok | (radius <= 1e-12 * np.sqrt(np.abs(value)))
        if floors is not None:
            relative = relative_d(current, scalings)
            # not done where a small decrement only says that the bound is flat: a D parameter
            # near zero (above its floor, where it is held) that Newton's step would raise, the
            # bound tending to a limit above the optimum as that D -> 0 (its derivatives in
            # log D vanish with D); only while the row's steps are taken (after a rejected one
            # the model is no guide)
            if flat_limits:
                small = (relative < _PLATEAU) & (relative > 2 * floors)
                check = (done & stepped & small.any(axis=1)).nonzero()[0]
                if check.size:
                    flat = _on_plateau(
                        relative[check],
                        small[check],
                        scalings,
                        U[check],
                        Ug[check],
                        curv[check],
                        units[check],
                    )
                    done[check[flat]] = False
            # optimal with a D parameter held at its floor is optimal on the floored set only
            # (M's entries spanning 1e9 need D beyond it): done there, but not converged
            floored = (relative[:, 1:] <= 2 * floors[1:]).any(axis=1)
            stop |= done & floored
            done &= ~floored
        if separation is not None:
            flat = sep < separation
            kink[index[flat]] = True
            stop |= flat
            done &= ~flat
        if creep is not None:
            if iteration >= creep:
                stop |= ~done & (decrement * _CREEP_FALL > history[:, 0])
            history = np.concatenate([history[:, 1:], decrement[:, None]], axis=1)
        converged[index[done]] = True
        finished = done | stop | (iteration == max_steps)
        if finished.any():
            at = index[finished]
            out.put(at, current.take(finished.nonzero()[0]))
            out_bound[at] = cert[finished]
            out_eig.put(at, now.take(finished.nonzero()[0]))
            out_terms.grad[at], out_terms.curv[at], out_terms.U[at] = (
                grad[finished],
                curv[finished],
                U[finished],
            )
            out_terms.ok[at], out_terms.units[at] = ok[finished], units[finished]
            moving = ~finished
            if not moving.any():
                break
            (
                index,
                Ma,
                value,
                grad,
                curv,
                U,
                Ug,
                sep,
                ok,
                cert,
                noise,
                level,
                tol,
                units,
                radius,
                stepped,
                history,
            ) = (
                X[moving]
                for X in (
                    index,
                    Ma,
                    value,
                    grad,
                    curv,
                    U,
                    Ug,
                    sep,
                    ok,
                    cert,
                    noise,
                    level,
                    tol,
                    units,
                    radius,
                    stepped,
                    history,
                )
            )
            current = current.take(moving.nonzero()[0])
            now = now.take(moving.nonzero()[0])
        nu = _trust_region_shift(curv, Ug, radius)
        damped = curv + nu[:, None]
        scaled = -np.einsum("sij,sj->si", U, Ug / damped)
        # the decrease the quadratic model promises for this step
        model = (Ug**2 / damped).sum(axis=1) - 0.5 * (curv * (Ug / damped) ** 2).sum(axis=1)
        step = scaled / units
        # and never more than _LOG_STEP in a log-scaling coordinate
        largest = np.abs(step[:, : n_d - 1]).max(axis=1, initial=0.0)
        scale = np.minimum(1.0, _LOG_STEP / np.maximum(largest, _TINY))
        step *= scale[:, None]
        model *= scale
        everyone = np.arange(len(index))
        trial, new, trial_value = trial_at(everyone, 1.0, step, current, Ma, level)
        fall = value - trial_value
        ratio = np.where(model > 0, fall / np.maximum(model, _TINY), -1.0)
        accept = (ratio >= _ACCEPT) & np.isfinite(trial_value)
        longer = accept & (scale == 1.0) & (fall > _EXTEND * model)
        rows = longer.nonzero()[0]
        factor = 1.0
        reach = np.abs(step[:, : n_d - 1]).max(axis=1, initial=0.0)
        for _ in range(extensions):
            rows = rows[2.0 * factor * reach[rows] <= _LOG_REACH]
            if rows.size == 0:
                break
            factor *= 2.0
            far, far_eig, far_value = trial_at(rows, factor, step, current, Ma, level)
            gain = (far_value < trial_value[rows]).nonzero()[0]
            if gain.size == 0:
                break
            take = rows[gain]
            trial.put(take, far.take(gain))
            for name in ("lam", "V", "W", "err"):
                getattr(new, name)[take] = getattr(far_eig, name)[gain]
            trial_value[take] = far_value[gain]
            radius[take] = np.maximum(radius[take], factor * vector_norm(scaled[take], 1))
            rows = take
        # the radius follows the model's quality
        length = vector_norm(scaled, 1) * scale
        radius = np.where(ratio < _SHRINK, _SHRINK * np.minimum(radius, length), radius)
        grow = (ratio > _GROW) & (length >= 0.9 * radius)
        radius = np.where(grow, 2.0 * radius, radius)
        keep = accept.nonzero()[0]
        stepped = accept
        if keep.size:
            current.put(keep, trial.take(keep))
            kept = new.take(keep)
            now.put(keep, kept)
            value[keep] = trial_value[keep]
            terms = reduced(kept, level[keep], current.take(keep))
            grad[keep], curv[keep], U[keep], ok[keep], units[keep] = terms
            Ug[keep] = np.einsum("sji,sj->si", U[keep], grad[keep])
            cert[keep] = kept.certified
            noise[keep] = kept.err
            if smoothing is None:
                sep[keep] = _separation(kept.lam)
    return NewtonResult(out_bound, out, converged, kink, out_eig, out_terms)


def top_pair(M: np.ndarray, frame: Frame, eig: Eigen | None = None) -> tuple[np.ndarray, Eigen]:
    """The top generalised eigenvectors u = L^-1 v (S, N, 2) of the pencil at ``frame``, in
    ascending order (D-orthonormal), and the eigen-decomposition there (``eig`` where given).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices (square layout).
    frame : Frame
        The point (D, G).
    eig : Eigen, optional
        :func:`evaluate` of ``M`` at ``frame`` when already known (not recomputed).

    Returns
    -------
    u : ndarray, complex, shape (S, N, 2)
        Second and top generalised eigenvectors, in that order.
    eig : Eigen
        The decomposition at ``frame``.
    """
    eig = evaluate(M, frame) if eig is None else eig
    V2 = eig.V[:, :, -2:]
    if frame.Linv.ndim == 2:
        return frame.Linv[:, :, None] * V2, eig
    return frame.Linv @ V2, eig


def _bloch(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """tr(B (I + n . sigma) / 2) = c + b . n for Hermitian 2 x 2 B (..., 2, 2): c, b (..., 3)."""
    c = 0.5 * np.real(B[..., 0, 0] + B[..., 1, 1])
    b = np.stack(
        [np.real(B[..., 0, 1]), -np.imag(B[..., 0, 1]), 0.5 * np.real(B[..., 0, 0] - B[..., 1, 1])],
        axis=-1,
    )
    return c, b


def pair_combination(eig: Eigen, scalings: Scalings, frame: Frame) -> np.ndarray:
    """At a double top eigenvalue, the combination of its two eigenvectors nearest stationarity.

    Where the optimum is a kink, the top two eigenvalues of the pencil meet and neither
    eigenvector is stationary; optimality means that some y y^H on their span (y of unit
    length, y y^H = (I + n . sigma) / 2 for a unit Bloch vector n) makes every derivative
    y^H B_k y vanish, B_k[p, q] = v_p^H (dA/dx_k - lambda dD/dx_k) v_q. Each condition is
    affine in n; the unit n of least squares solves the secular equation of the
    sphere-constrained problem.

    Parameters
    ----------
    eig : Eigen
        :func:`evaluate` at ``frame``.
    scalings : Scalings
        The structure's D and G basis (the derivatives B_k are along its parameters).
    frame : Frame
        The point (D, G), whose L^-1 takes the combination back to M's coordinates.

    Returns
    -------
    ndarray, complex, shape (S, N)
        The generalised eigenvector combination u = L^-1 (y1 v1 + y2 v2).
    """
    N = eig.lam.shape[1]
    cols = np.array([N - 2, N - 1])
    alpha, beta = derivative_forms(eig, scalings, cols)
    B = alpha[:, :, cols, :] - eig.top[:, None, None, None] * beta[:, :, cols, :]
    c, b = _bloch(B)  # (S, K), (S, K, 3)
    # min |c + b n|^2 over |n| = 1: n = -(H + t I)^-1 b^T c with t > -h_min and |n(t)| = 1
    h, U = np.linalg.eigh(np.swapaxes(b, 1, 2) @ b)
    r = np.einsum("sji,sj->si", U, np.einsum("skj,sk->sj", b, c))
    floor = -h[:, 0] + 1e-12 * (np.abs(h[:, -1]) + _TINY)
    t = np.maximum(-h[:, 0] + np.abs(r[:, 0]), floor)  # |n(t)| <= 1 from here on
    with np.errstate(all="ignore"):
        for _ in range(30):
            q = r / (h + t[:, None])
            norm = np.maximum(np.sqrt(np.sum(q**2, axis=1)), _TINY)
            slope = np.sum(q**2 / (h + t[:, None]), axis=1) / norm**3
            # Newton on 1 / |n(t)| - 1, nearly linear in t
            t = np.maximum(t - (1.0 / norm - 1.0) / slope, floor)
        n = -np.einsum("sij,sj->si", U, r / (h + t[:, None]))
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), _TINY)
    # where the secular equation broke down (a degenerate case), the top eigenvector itself
    n = np.where(np.all(np.isfinite(n), axis=1, keepdims=True), n, [0.0, 0.0, -1.0])
    theta = np.arccos(np.clip(n[:, 2], -1.0, 1.0))
    phi = np.arctan2(n[:, 1], n[:, 0])
    # column 0 is the second eigenvector, column 1 the top one (ascending order)
    v = np.cos(theta / 2)[:, None] * eig.V[:, :, N - 2]
    v = v + (np.exp(1j * phi) * np.sin(theta / 2))[:, None] * eig.V[:, :, N - 1]
    if frame.Linv.ndim == 2:
        return frame.Linv * v
    return np.einsum("sij,sj->si", frame.Linv, v)
