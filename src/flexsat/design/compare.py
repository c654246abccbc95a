"""EA beside plain pole placement (scipy's YT, which comes with :func:`flexsat.design.design`)
and an LQR of the same bandwidth (:mod:`flexsat.design.lqr`), each closed on the spacecraft:
stability, attitude modes, coupling (:func:`compare_designs`).

With integral action (``[design] integral = true``) all three are designed on the plant with
the three attitude-error integrators (:func:`flexsat.design.tracking.augmented_plant`) and
compared on that loop: YT places the same eigenvalues as EA, the integrators' included; the
LQR's weights on the angles and on the integrals are tuned until its attitude modes have EA's
natural frequencies and its integrator modes EA's integrator eigenvalues' moduli.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import scipy.optimize

from flexsat import modal
from flexsat.design.assign import coupling, decoupling_groups
from flexsat.design.lqr import lqr_matching_bandwidth
from flexsat.design.result import Design
from flexsat.design.tracking import augmented_plant
from flexsat.names import AXES, COORDINATE_KINDS
from flexsat.stability import not_unstable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.spacecraft import Spacecraft

__all__ = [
    "LABELS",
    "AxisMode",
    "ComparedDesign",
    "DesignComparison",
    "by_frequency",
    "compare_designs",
]

LABELS: Mapping[str, str] = {
    "ea": "EA",
    "pole_placement": "pole placement (scipy YT)",
    "lqr": "LQR",
}
"""The compared designs by key, with the name tables and figures give them."""


def by_frequency(eigenvalues: np.ndarray) -> np.ndarray:
    """Eigenvalues by natural frequency |lambda|, then the positive imaginary part first.

    The key of a conjugate pair is computed from (Re, |Im|), so both members get the same
    frequency bit for bit and stay together, the upper one first; real eigenvalues of equal
    magnitude go by their real part.

    Parameters
    ----------
    eigenvalues : ndarray of complex, shape (n,)
        Any order (LAPACK's), rad/s.

    Returns
    -------
    ndarray of complex, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> by_frequency(np.array([-3.0, -1 - 2j, -0.5, -1 + 2j]))
    array([-0.5+0.j, -1. +2.j, -1. -2.j, -3. +0.j])
    """
    values = np.asarray(eigenvalues, dtype=complex)
    frequency = np.abs(values.real + 1j * np.abs(values.imag))
    return values[np.lexsort((values.real, -values.imag, frequency))]


@dataclass(frozen=True)
class AxisMode:
    """The closed-loop mode of one attitude axis.

    Attributes
    ----------
    eigenvalue : complex
        Its eigenvalue with Im >= 0, rad/s.
    damping : float
        Damping ratio.
    natural_frequency : float
        ``|eigenvalue|``, rad/s.
    """

    eigenvalue: complex
    damping: float
    natural_frequency: float


@dataclass(frozen=True)
class ComparedDesign:
    """One design of the comparison, closed on the spacecraft.

    Attributes
    ----------
    key : str
        ``"ea"``, ``"pole_placement"`` or ``"lqr"`` (:data:`LABELS`).
    gain : ndarray, shape (3, 2 nq)
        K of u = K x.
    condition_number : float
        Of the closed-loop eigenvector matrix (unit columns).
    gain_norm : float
        Frobenius norm of K.
    notes : str
        How it was designed ("" for EA).
    stable : bool
        No closed-loop eigenvalue in the right half-plane
        (:func:`flexsat.stability.not_unstable`).
    largest_real_part : float
        Of the closed-loop eigenvalues, 1/s.
    closed_loop_eigenvalues : ndarray of complex, shape (2 nq,)
        rad/s, by natural frequency |lambda|, the positive imaginary part of a pair first (an
        order that does not depend on LAPACK's, so that two runs compare entry by entry).
    axes : mapping of str to AxisMode
        The mode of each attitude axis.
    coupling : mapping of str to mapping of str to float
        Axis -> coordinate kind -> ``max |v[kind]| / |v[axis]|`` in the axis mode's
        eigenvector (NaN for the axis itself).
    integral_gain : ndarray, shape (3, 3), or None
        K_i of ``u = K x + K_i z`` with integral action (the closed loop and its eigenvalues
        are then those with the integrators); None otherwise.
    integrator_eigenvalues : mapping of str to complex
        Axis -> the eigenvalue of its integrator mode, rad/s (empty without integral action).
    """

    key: str
    gain: np.ndarray
    condition_number: float
    gain_norm: float
    notes: str
    stable: bool
    largest_real_part: float
    closed_loop_eigenvalues: np.ndarray
    axes: Mapping[str, AxisMode]
    coupling: Mapping[str, Mapping[str, float]]
    integral_gain: np.ndarray | None = None
    integrator_eigenvalues: Mapping[str, complex] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The design's name in tables and figures."""
        return LABELS[self.key]

    def worst_coupling(self, rules: Mapping[str, Sequence[str]]) -> float:
        """The largest coupling over some decoupling rules.

        Parameters
        ----------
        rules : mapping of str to sequence of str
            Axis -> the coordinate kinds its mode must not move.

        Returns
        -------
        float
        """
        return max(self.coupling[axis][kind] for axis in rules for kind in rules[axis])

    def as_dict(self) -> dict[str, Any]:
        """Every number, for ``results.json``."""
        integral: dict[str, Any] = {}
        if self.integral_gain is not None:
            integral = {
                "integral_gain": self.integral_gain,
                "integrator_eigenvalues": dict(self.integrator_eigenvalues),
            }
        return {
            "stable": self.stable,
            "largest_real_part": self.largest_real_part,
            "closed_loop_eigenvalues": self.closed_loop_eigenvalues,
            "axes": {
                axis: {
                    "eigenvalue": mode.eigenvalue,
                    "damping": mode.damping,
                    "natural_frequency": mode.natural_frequency,
                }
                for axis, mode in self.axes.items()
            },
            "coupling": {axis: dict(kinds) for axis, kinds in self.coupling.items()},
            "gain": self.gain,
            "condition_number": self.condition_number,
            "gain_norm": self.gain_norm,
            "notes": self.notes,
            **integral,
        }


@dataclass(frozen=True)
class DesignComparison:
    """EA beside pole placement and LQR on one spacecraft.

    Attributes
    ----------
    designs : mapping of str to ComparedDesign
        By key, EA first (pole placement is missing when scipy's YT failed).
    rules : mapping of str to tuple of str
        The decoupling rules of the EA design (axis -> coordinate kinds).
    kinds : tuple of str
        The coordinate kinds the spacecraft has, then its appendages' names (the columns of
        ``coupling``).
    """

    designs: Mapping[str, ComparedDesign]
    rules: Mapping[str, tuple[str, ...]]
    kinds: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """Design key -> its numbers, for ``results.json``."""
        return {key: design.as_dict() for key, design in self.designs.items()}

    def plot(self, ax: Sequence[Axes] | None = None) -> Figure:
        """Draw the decoupling of every design as heat maps side by side.

        Parameters
        ----------
        ax : sequence of matplotlib.axes.Axes, optional
            One per design; a new figure when omitted.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.design.figure import decoupling_heatmap

        return decoupling_heatmap(
            {
                d.label: [[d.coupling[a][k] for k in self.kinds] for a in AXES]
                for d in self.designs.values()
            },
            AXES,
            ["flexion" if k == "bending" else k for k in self.kinds],
            required=[[k in self.rules.get(a, ()) for k in self.kinds] for a in AXES],
            ax=ax,
        )


def _axis_modes(found: Sequence[Any], targets: Mapping[str, complex] | None) -> dict[str, Any]:
    """The closed-loop mode of each attitude axis.

    With ``targets`` (the eigenvalues assigned to each axis) the mode at that eigenvalue, as
    :func:`flexsat.design.design` measures decoupling; without (LQR), the distinct modes holding
    the most energy in each axis's coordinate.
    """
    if targets is not None:
        return {
            axis: min(found, key=lambda m, lam=complex(targets[axis]): abs(m.eigenvalue - lam))
            for axis in AXES
        }
    shares = np.array([m.shares[: len(AXES)] for m in found])
    rows, cols = scipy.optimize.linear_sum_assignment(-shares)
    return {AXES[c]: found[r] for r, c in zip(rows, cols, strict=True)}


def _closed_loop_modes(spacecraft: Spacecraft, closed: np.ndarray) -> list[modal.Mode]:
    return modal.modes(
        closed,
        spacecraft.state_names,
        spacecraft.coordinate_kinds,
        mass=np.diagonal(spacecraft.mass),
    )[0]


class _LoopMode(NamedTuple):
    """A mode of the loop with integrators: its eigenvalue and the plant part of its vector."""

    eigenvalue: complex
    damping: float
    natural_frequency: float
    vector: np.ndarray


def _integral_loop_modes(
    spacecraft: Spacecraft, closed: np.ndarray, targets: Mapping[str, complex] | None
) -> tuple[dict[str, _LoopMode], dict[str, complex]]:
    """The attitude mode and the integrator mode of each axis in the loop ``[x, z]``.

    With ``targets`` (axis, and ``"<axis> integral"``, to the assigned eigenvalue) each mode is
    the one at its assigned eigenvalue; without (LQR) each axis takes the oscillatory mode, and
    its integrator the real mode, with the most energy (mass-weighted coordinates) in its angle.
    """
    nq = spacecraft.n_coordinates
    eigenvalues, vectors = np.linalg.eig(closed)
    energy = np.diagonal(spacecraft.mass)[:, None] * np.abs(vectors[:nq]) ** 2
    shares = energy[:3] / np.maximum(energy.sum(axis=0), np.finfo(float).tiny)
    tol = 1e-9 * max(float(np.abs(eigenvalues).max()), 1.0)
    upper = np.flatnonzero(eigenvalues.imag > tol)
    real = np.flatnonzero(np.abs(eigenvalues.imag) <= tol)

    def assigned(columns: np.ndarray) -> dict[str, int]:
        rows, cols = scipy.optimize.linear_sum_assignment(-shares[:, columns])
        return {AXES[r]: int(columns[c]) for r, c in zip(rows, cols, strict=True)}

    def nearest(columns: np.ndarray, suffix: str) -> dict[str, int]:
        assert targets is not None
        return {
            axis: int(columns[np.argmin(np.abs(eigenvalues[columns] - targets[axis + suffix]))])
            for axis in AXES
        }

    chosen = assigned(upper) if targets is None else nearest(upper, "")
    slow = assigned(real) if targets is None else nearest(real, " integral")
    named = {}
    for axis, j in chosen.items():
        lam = complex(eigenvalues[j])
        named[axis] = _LoopMode(lam, -lam.real / abs(lam), abs(lam), vectors[: 2 * nq, j])
    return named, {axis: complex(eigenvalues[j]) for axis, j in slow.items()}


def _compared(
    spacecraft: Spacecraft,
    key: str,
    gain: np.ndarray,
    targets: Mapping[str, complex] | None,
    *,
    condition: float,
    gain_norm: float,
    notes: str,
    table_3: Mapping[tuple[str, str], float] | None = None,
    integral: np.ndarray | None = None,
) -> ComparedDesign:
    """A design closed on the spacecraft: stability, attitude modes and their coupling.

    ``table_3`` gives the couplings of the decoupling pairs as :func:`flexsat.design.design`
    computed them (from the assignment's own eigenvectors, so that the comparison agrees with
    ``flexsat design``); the other cells come from an eigen-decomposition of A + B K, which
    resolves couplings down to ~1e-10. With ``integral`` (K_i) the loop is the plant with the
    integrators, ``[x, z]``, and the couplings are on the plant part of its eigenvectors.
    """
    a, b = spacecraft.state_matrices()
    integrators: dict[str, complex] = {}
    if integral is None:
        closed = a + b @ gain
        named: Mapping[str, Any] = _axis_modes(_closed_loop_modes(spacecraft, closed), targets)
    else:
        a_aug, b_aug = augmented_plant(a, b)
        closed = a_aug + b_aug @ np.hstack([gain, integral])
        named, integrators = _integral_loop_modes(spacecraft, closed, targets)
    groups = decoupling_groups(spacecraft)
    eigenvalues = by_frequency(np.linalg.eigvals(closed))
    couplings = {
        axis: {
            kind: float("nan") if kind == axis else coupling(named[axis].vector, groups, axis, kind)
            for kind in _columns(spacecraft)
        }
        for axis in AXES
    }
    for (axis, kind), value in (table_3 or {}).items():
        couplings[axis][kind] = value
    return ComparedDesign(
        key=key,
        gain=gain,
        condition_number=condition,
        gain_norm=gain_norm,
        notes=notes,
        stable=not_unstable(eigenvalues),
        largest_real_part=float(np.max(eigenvalues.real)),
        closed_loop_eigenvalues=eigenvalues,
        axes={
            axis: AxisMode(
                named[axis].eigenvalue, named[axis].damping, named[axis].natural_frequency
            )
            for axis in AXES
        },
        coupling=couplings,
        integral_gain=integral,
        integrator_eigenvalues=integrators,
    )


def compare_designs(spacecraft: Spacecraft, design: Design) -> DesignComparison:
    """Close EA, scipy's YT pole placement and an LQR of the same bandwidth on the spacecraft.

    Parameters
    ----------
    spacecraft : Spacecraft
        The model the design was made for.
    design : Design
        The EA design (:func:`flexsat.design.design`); it carries YT's gain for the same
        eigenvalues.

    Returns
    -------
    DesignComparison
        The LQR's state weights are tuned until its attitude modes have the EA design's natural
        frequencies (:func:`lqr_matching_bandwidth`). With the design's integral action, every
        design has integrators and is compared on the loop with them (module description).
    """
    n = 2 * spacecraft.n_coordinates
    targets = {axis: complex(lam) for axis, lam in design.options.eigenvalues.items()}
    # the integrators' assigned eigenvalues (rows "<axis> integral" of Table 4)
    targets |= {m.name: complex(m.desired) for m in design.modes if m.kind == "integral"}
    designs = {
        "ea": _compared(
            spacecraft,
            "ea",
            design.gain,
            targets,
            condition=design.condition_number,
            gain_norm=design.gain_norm,
            notes="",
            table_3={(pair.mode, pair.source): pair.ea for pair in design.decoupling},
            integral=design.integral_gain,
        )
    }
    if design.pole_placement_gain is not None:
        designs["pole_placement"] = _compared(
            spacecraft,
            "pole_placement",
            design.pole_placement_gain,
            targets,
            condition=design.pole_placement_condition_number,
            gain_norm=design.pole_placement_gain_norm,
            notes="Pole placement: scipy.signal.place_poles (YT) with the EA eigenvalues.",
            table_3={
                (pair.mode, pair.source): pair.pole_placement
                for pair in design.decoupling
                if pair.pole_placement is not None
            },
            integral=design.pole_placement_integral_gain,
        )
    found, integral = _lqr(spacecraft, designs["ea"])
    designs["lqr"] = _compared(
        spacecraft,
        "lqr",
        found.gain[:, :n],
        None,
        condition=found.condition_number,
        gain_norm=found.gain_norm,
        notes=f"LQR: {found.notes}.",
        integral=integral,
    )
    return DesignComparison(
        designs=designs,
        rules={axis: tuple(kinds) for axis, kinds in design.options.decoupling.items()},
        kinds=_columns(spacecraft),
    )


def _lqr(spacecraft: Spacecraft, ea: ComparedDesign) -> tuple[Any, np.ndarray | None]:
    """The LQR of EA's bandwidth, on the plant with the integrators when EA has them."""
    a, b = spacecraft.state_matrices()
    index = [spacecraft.coordinate_kinds.index(axis) for axis in AXES]
    bandwidths = [ea.axes[axis].natural_frequency for axis in AXES]
    if ea.integral_gain is None:

        def frequencies(closed: np.ndarray) -> np.ndarray:
            named = _axis_modes(_closed_loop_modes(spacecraft, closed), None)
            return np.array([named[axis].natural_frequency for axis in AXES])

        return lqr_matching_bandwidth(a, b, index, bandwidths, frequencies), None
    n = a.shape[0]
    a_aug, b_aug = augmented_plant(a, b)
    slow = np.array([abs(ea.integrator_eigenvalues[axis]) for axis in AXES])

    def loop_frequencies(closed: np.ndarray) -> np.ndarray:
        named, integrators = _integral_loop_modes(spacecraft, closed, None)
        # An axis without a real mode has no integrator mode to match: NaN fails the match.
        return np.array(
            [named[axis].natural_frequency for axis in AXES]
            + [abs(integrators.get(axis, np.nan)) for axis in AXES]
        )

    # The rigid-axis start for the angles; z = int q weighs like q times the integrator's rate^2.
    authority = np.abs(b[[i + n // 2 for i in index]]).max(axis=1)
    q = (np.asarray(bandwidths) ** 2 / authority) ** 2
    found = lqr_matching_bandwidth(
        a_aug,
        b_aug,
        [*index, n, n + 1, n + 2],
        [*bandwidths, *slow],
        loop_frequencies,
        start=[*q, *(q * slow**2)],
    )
    return found, found.gain[:, n:]


def _columns(spacecraft: Spacecraft) -> tuple[str, ...]:
    """The coordinate kinds the spacecraft has, then its appendages (the coupling columns)."""
    kinds = tuple(k for k in COORDINATE_KINDS if k in spacecraft.coordinate_kinds)
    return kinds + tuple(a.name for a in spacecraft.params.appendages)
