"""The D and G scalings of the D-G upper bound of mu, for a block structure.

The bound of Fan, Tits and Doyle (1991) holds for every Hermitian D > 0 and Hermitian G that
commute with the structure's perturbations, G being zero off the real blocks:

- a full complex block: D = d I (one parameter), no G;
- a repeated scalar of multiplicity r: D any Hermitian r x r matrix (r^2 real parameters, the
  ``hermitian`` layout) or a diagonal one (r parameters); on a real scalar G likewise.

Both are real linear combinations of basis matrices, D = sum_k x_k E_k and G = sum_l y_l F_l,
orthonormal in the Frobenius inner product, the diagonal ones of each block first. They are kept
as sparse entries (parameter k, slot a, slot b, coefficient c: E_k[a, b] = c), which makes the
products the algorithms need (v^H E_k w for every k, E_k w) a few gathers and one small matrix
product, whatever the layout. Nothing here knows where M comes from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.robust.blocks import BlockStructure

__all__ = ["Scalings", "hermitian", "vector_norm"]


def vector_norm(X: np.ndarray, axis: int | tuple[int, int], keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(X, axis=axis, keepdims=keepdims)`` (the 2-norm of vectors, the
    Frobenius norm of matrices), its own sum of Re(conj(X) X), the same to the last bit, without
    its per-call overhead (the many small calls of Newton's iteration, the power iteration and
    the ascent).

    Parameters
    ----------
    X : ndarray
        Real or complex array.
    axis : int or tuple of two ints
        The axis of the vectors, or the two axes of the matrices.
    keepdims : bool, optional
        Keep the reduced axes with size one.

    Returns
    -------
    ndarray
        The norms (float).

    Examples
    --------
    >>> import numpy as np
    >>> float(vector_norm(np.array([[3.0, 4j]]), 1)[0])
    5.0
    """
    return np.sqrt(np.add.reduce((X.conj() * X).real, axis=axis, keepdims=keepdims))


def hermitian(X: np.ndarray) -> np.ndarray:
    """The Hermitian part of each matrix of a stack.

    Parameters
    ----------
    X : ndarray, shape (..., N, N)
        Square matrices.

    Returns
    -------
    ndarray, shape (..., N, N)
        (X + X^H) / 2.
    """
    return 0.5 * (X + np.conj(np.swapaxes(X, -1, -2)))


@dataclass(frozen=True)
class _Entries:
    """Sparse basis matrices: B_k[a, b] = coef for every (param, a, b, coef), ``count`` of them,
    in an N x N layout."""

    param: np.ndarray
    a: np.ndarray
    b: np.ndarray
    coef: np.ndarray
    count: int
    size: int

    @property
    def reduce(self) -> np.ndarray:
        """(count, n_entries): sums entries into their parameter."""
        R = np.zeros((self.count, self.param.size))
        R[self.param, np.arange(self.param.size)] = 1.0
        return R

    @property
    def place(self) -> np.ndarray:
        """(N * N, n_entries): puts entries at their (a, b) position of a flattened matrix."""
        R = np.zeros((self.size * self.size, self.param.size))
        R[self.a * self.size + self.b, np.arange(self.param.size)] = 1.0
        return R

    def dense(self) -> np.ndarray:
        """The basis matrices, shape (count, N, N)."""
        out = np.zeros((self.count, self.size, self.size), complex)
        np.add.at(out, (self.param, self.a, self.b), self.coef)
        return out


def _block_basis(slots: np.ndarray, hermitian: bool) -> list[list[tuple[int, int, complex]]]:
    """Orthonormal Hermitian basis of one block's r x r scalings, diagonal matrices first."""
    r = slots.size
    basis = [[(int(slots[i]), int(slots[i]), 1.0 + 0j)] for i in range(r)]
    if hermitian:
        h = np.sqrt(0.5)
        for i in range(r):
            for j in range(i + 1, r):
                a, b = int(slots[i]), int(slots[j])
                basis.append([(a, b, h + 0j), (b, a, h + 0j)])
                basis.append([(a, b, 1j * h), (b, a, -1j * h)])
    return basis


def _entries(matrices: list[list[tuple[int, int, complex]]], size: int) -> _Entries:
    rows = [(k, a, b, c) for k, entries in enumerate(matrices) for a, b, c in entries]
    if not rows:
        empty = np.zeros(0, dtype=int)
        return _Entries(empty, empty, empty, np.zeros(0, complex), 0, size)
    k, a, b, c = (np.array(x) for x in zip(*rows, strict=True))
    return _Entries(k, a, b, c.astype(complex), len(matrices), size)


class Scalings:
    """Basis of the D and G scalings of a block structure.

    Parameters
    ----------
    structure : BlockStructure
        The validated structure (square layout of size N).
    hermitian : bool, optional
        Full Hermitian D and G blocks on repeated scalars (the tightest bound) or diagonal ones.

    Attributes
    ----------
    n_d, n_g : int
        Number of D and G parameters.
    d_slot : ndarray of int, shape (n_d,)
        A slot of each D parameter (where the scalings are diagonal, D's value there is the
        parameter's).
    d_unit : ndarray, shape (n_d,)
        The entry of each D basis matrix at ``d_slot``: where the scalings are diagonal, a step
        x_k in local coordinates multiplies D there by exp(d_unit_k x_k).
    d_real : ndarray of bool, shape (n_d,)
        The D parameter belongs to a real block (which has G scalings too).
    diagonal : bool
        Every basis matrix is diagonal (then D, G and their square roots are vectors).
    blocks : list of (Block, slice of D parameters, slice of G parameters)
        Where each block's parameters are; a full block has one D parameter (D = d I).
    """

    def __init__(self, structure: BlockStructure, hermitian: bool = True) -> None:
        d_mats: list[list[tuple[int, int, complex]]] = []
        g_mats: list[list[tuple[int, int, complex]]] = []
        self.blocks = []
        for blk in structure.blocks:
            slots = np.arange(blk.start, blk.start + blk.size)
            if blk.repeated:
                sub = _block_basis(slots, hermitian)
            else:
                scale = 1.0 / np.sqrt(blk.size)
                sub = [[(int(s), int(s), scale + 0j) for s in slots]]
            k0, l0 = len(d_mats), len(g_mats)
            d_mats += sub
            if blk.kind == "real":
                g_mats += sub
            self.blocks.append((blk, slice(k0, len(d_mats)), slice(l0, len(g_mats))))
        self.structure = structure
        self.size = structure.size
        self._d = _entries(d_mats, structure.size)
        self._g = _entries(g_mats, structure.size)
        self.n_d = self._d.count
        self.n_g = self._g.count
        self.diagonal = bool(np.all(self._d.a == self._d.b) and np.all(self._g.a == self._g.b))
        self._reduce_d = self._d.reduce
        self._reduce_g = self._g.reduce
        self._place_d, self._place_g = self._d.place, self._g.place
        # where each parameter's entries start (they are listed parameter by parameter), for
        # the forms summed by parameter
        self._starts_d, self._starts_g = (
            np.searchsorted(e.param, np.arange(e.count)) for e in (self._d, self._g)
        )
        # the forms' sums by parameter: the indicator product where a parameter has more than
        # two entries, None (sums of consecutive pairs) otherwise
        self._form_sums_d, self._form_sums_g = (
            None if np.all(np.bincount(e.param, minlength=1) <= 2) else R
            for e, R in ((self._d, self._reduce_d), (self._g, self._reduce_g))
        )
        # per-slot values of diagonal basis matrices: (count, N)
        self._slots_d, self._slots_g = (
            np.real(e.dense()[:, np.arange(e.size), np.arange(e.size)]) for e in (self._d, self._g)
        )
        # a slot of each D parameter (its block's value of D where the scalings are diagonal),
        # and whether its block has a G scaling (real blocks)
        first = np.unique(self._d.param, return_index=True)[1]
        self.d_slot = self._d.a[first]
        self.d_unit = np.real(self._d.coef[first])
        self.d_real = np.zeros(self.n_d, dtype=bool)
        for blk, ds, _ in self.blocks:
            self.d_real[ds] = blk.kind == "real"
        # trace of each D basis matrix (the normalisation trace D = N is linear in x)
        self.trace_d = np.real(self._reduce_d @ np.where(self._d.a == self._d.b, self._d.coef, 0))

    # -- dense forms ---------------------------------------------------------------------------

    def dense_d(self) -> np.ndarray:
        """The D basis matrices E_k, shape (n_d, N, N)."""
        return self._d.dense()

    def dense_g(self) -> np.ndarray:
        """The G basis matrices F_l, shape (n_g, N, N)."""
        return self._g.dense()

    def d_matrix(self, x: np.ndarray) -> np.ndarray:
        """D = sum_k x_k E_k.

        Parameters
        ----------
        x : ndarray, shape (S, n_d)
            D parameters.

        Returns
        -------
        ndarray, shape (S, N, N)
        """
        return _combine(x, self._d, self._place_d)

    def g_matrix(self, y: np.ndarray) -> np.ndarray:
        """G = sum_l y_l F_l.

        Parameters
        ----------
        y : ndarray, shape (S, n_g)
            G parameters.

        Returns
        -------
        ndarray, shape (S, N, N)
        """
        return _combine(y, self._g, self._place_g)

    def d_coordinates(self, D: np.ndarray) -> np.ndarray:
        """x with D = sum_k x_k E_k (orthonormal projection on the span).

        Parameters
        ----------
        D : ndarray, shape (S, N, N)
            Matrices in the span of the D basis.

        Returns
        -------
        ndarray, shape (S, n_d)
        """
        return np.real(D[:, self._d.a, self._d.b] * np.conj(self._d.coef)) @ self._reduce_d.T

    def g_coordinates(self, G: np.ndarray) -> np.ndarray:
        """y with G = sum_l y_l F_l (orthonormal projection on the span).

        Parameters
        ----------
        G : ndarray, shape (S, N, N)
            Matrices in the span of the G basis.

        Returns
        -------
        ndarray, shape (S, n_g)
        """
        return np.real(G[:, self._g.a, self._g.b] * np.conj(self._g.coef)) @ self._reduce_g.T

    def block_diagonal(self, x: np.ndarray) -> np.ndarray:
        """The D of scalings x as per-slot values; only for ``diagonal``.

        Parameters
        ----------
        x : ndarray, shape (S, n_d)
            D parameters.

        Returns
        -------
        ndarray, shape (S, N)
        """
        return x @ self._slots_d

    def g_diagonal(self, y: np.ndarray) -> np.ndarray:
        """The G of scalings y as per-slot values; only for ``diagonal``.

        Parameters
        ----------
        y : ndarray, shape (S, n_g)
            G parameters.

        Returns
        -------
        ndarray, shape (S, N)
        """
        return y @ self._slots_g

    # -- products with vectors -----------------------------------------------------------------

    def d_forms(self, X: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """The forms X_p^H E_k Z_q of the D basis.

        Parameters
        ----------
        X : ndarray, shape (S, N, P)
            Left vectors (columns).
        Z : ndarray, shape (S, N, Q)
            Right vectors (columns).

        Returns
        -------
        ndarray, shape (S, n_d, P, Q)
        """
        return _forms(X, Z, self._d, self._starts_d, self._form_sums_d)

    def g_forms(self, X: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """The forms X_p^H F_l Z_q of the G basis.

        Parameters
        ----------
        X : ndarray, shape (S, N, P)
            Left vectors (columns).
        Z : ndarray, shape (S, N, Q)
            Right vectors (columns).

        Returns
        -------
        ndarray, shape (S, n_g, P, Q)
        """
        return _forms(X, Z, self._g, self._starts_g, self._form_sums_g)

    def g_traces(self, X: np.ndarray) -> np.ndarray:
        """The traces tr(F_l X) with the G basis.

        Parameters
        ----------
        X : ndarray, shape (S, N, N)
            Matrices.

        Returns
        -------
        ndarray, shape (S, n_g)
        """
        values = X[:, self._g.b, self._g.a] * self._g.coef
        return values @ self._reduce_g.T

    def d_apply(self, X: np.ndarray) -> np.ndarray:
        """The products E_k X with the D basis.

        Parameters
        ----------
        X : ndarray, shape (S, N, P)
            Matrices.

        Returns
        -------
        ndarray, shape (S, n_d, N, P)
        """
        S, N, P = X.shape
        # each entry is the only one of its parameter on its row a: E_k X is a scatter of the
        # entries' rows of X (no sums)
        out = np.zeros((S, self.n_d, N, P), np.result_type(X, complex))
        out[:, self._d.param, self._d.a, :] = np.take(X, self._d.b, axis=1) * self._d.coef[:, None]
        return out


def _combine(x: np.ndarray, entries: _Entries, place: np.ndarray) -> np.ndarray:
    N = entries.size
    values = x[:, entries.param] * entries.coef
    return (values @ place.T).reshape(x.shape[0], N, N)


def _forms(
    X: np.ndarray, Z: np.ndarray, entries: _Entries, starts: np.ndarray, reduce: np.ndarray | None
) -> np.ndarray:
    S, _, P = X.shape
    Q = Z.shape[2]
    if entries.count == 0:
        return np.zeros((S, 0, P, Q), complex)
    terms = np.take(np.conj(X), entries.a, axis=1)[:, :, :, None]
    terms = terms * np.take(Z, entries.b, axis=1)[:, :, None, :]
    terms *= entries.coef[None, :, None, None]
    if entries.param.size == entries.count:  # one entry per parameter
        return terms
    if reduce is None:
        # at most two entries per parameter, consecutive: their sums, O(entries P Q) (where the
        # product with the (count, entries) indicator costs O(count entries P Q)), are those
        # of that product (a + b, the zeros adding nothing)
        return np.add.reduceat(terms, starts, axis=1)
    # more (a full block's D = d I): the product, whose order of summation is BLAS's
    return (reduce @ terms.reshape(S, -1, P * Q)).reshape(S, entries.count, P, Q)
