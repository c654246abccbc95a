"""Open-loop (or closed-loop) modal analysis: eigenvalues, damping, natural frequency, mode names.

Each mode is one conjugate pair (listed by its eigenvalue with Im > 0) or one real pair (listed
by the larger eigenvalue, the positive one of a ``+-a`` pair). It is named from where its
eigenvector's energy lies: the share of each coordinate is ``m_i |v_i|^2`` over the position
part of the eigenvector, with ``m_i`` the diagonal of the mass matrix when known (unit weights
otherwise). Modes dominated by roll, pitch or yaw are ``"orbital"`` and named after the axis;
the others are ``"bending"`` modes, named ``"bending <k>"`` or ``"torsion <k>"`` after the
dominant panel mode index k, with ``"symmetric"`` (both panels' coordinates in phase, the
hub-coupled mode) or ``"antisymmetric"`` (in anti-phase, the hub at rest: the clamped panel
frequency) when there are two panels. Panel coordinates follow the names of
:func:`flexsat.spacecraft.assemble.coordinates` (``q<i>``, ``r<i>``, ``q<i>_<k>``, ...). A mode
held mostly by an appendage's coordinates (``antenna.mode2``) is named after it
(``"antenna mode 2"``), or after a pair of appendages (``"left/right bending 1 symmetric"``)
when the same coordinate of a second one holds a comparable share.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from flexsat.errors import InputError
from flexsat.names import AXES, COORDINATE_KINDS, PARTICIPATION_ROWS

if TYPE_CHECKING:
    import control

    from flexsat.spacecraft import Spacecraft

__all__ = ["GROUPS", "ModalAnalysis", "ModalSweep", "Mode", "analyse", "modes", "sweep"]

GROUPS = COORDINATE_KINDS
"""Coordinate groups, the columns of :attr:`ModalAnalysis.coupling` (the coordinate kinds)."""

_PANEL_NAME = re.compile(r"^[qr](\d+)(?:_(\d+))?$")
_APPENDAGE_NAME = re.compile(r"^(\w+)\.(mode|bending|torsion)(\d+)$")


@dataclass(frozen=True, eq=False)
class Mode:
    """One mode: a conjugate pair or a real pair of eigenvalues.

    Attributes
    ----------
    name : str
        E.g. ``"roll"``, ``"bending 1 antisymmetric"``, ``"torsion 2"``.
    kind : str
        ``"orbital"`` or ``"bending"`` (every flexible mode, bending or torsion).
    eigenvalue : complex
        The representative eigenvalue (Im >= 0; for a real pair the larger one), rad/s.
    partner : complex
        The other eigenvalue of the pair, rad/s.
    damping : float
        Damping ratio ``-Re / |lambda|`` of the representative (-1 for an unstable real one, NaN
        for a zero eigenvalue).
    natural_frequency : float
        ``|lambda|`` of the representative, rad/s.
    shares : ndarray, shape (len(GROUPS),)
        Energy share of each coordinate group (sums to 1).
    vector : ndarray, shape (n,)
        Right eigenvector of the representative, normalised to unit length.
    """

    name: str
    kind: str
    eigenvalue: complex
    partner: complex
    damping: float
    natural_frequency: float
    shares: np.ndarray
    vector: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields: name, kind, eigenvalue [re, im], damping, natural_frequency.

        A zero eigenvalue (a rigid mode without stiffness) has no damping ratio: its
        ``damping`` is null and ``damping_undefined`` says why.
        """
        document = {
            "name": self.name,
            "kind": self.kind,
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "damping": float(self.damping),
            "natural_frequency": float(self.natural_frequency),
        }
        if not np.isfinite(self.damping):
            document["damping_undefined"] = "zero eigenvalue: no damping ratio"
        return document


@dataclass(frozen=True, eq=False)
class ModalAnalysis:
    """The modes of a system.

    Attributes
    ----------
    modes : tuple of Mode
        Orbital modes (roll, pitch, yaw) first, then flexible modes by natural frequency.
    coupling : ndarray, shape (n_modes, len(GROUPS))
        Energy share of each coordinate group (:data:`GROUPS`) in each mode: the off-dominant
        entries measure how much a mode couples the groups.
    groups : tuple of str
        Column names of ``coupling``.
    effective : bool
        True when the model's orbital terms are effective (calibrated), not physical.
    note : str or None
        What an output must say about the model (None for a physical model).
    name : str
        The system's name.
    retained : mapping of str to tuple of 6 float
        Per appendage of the model, the share of its rigid mass and inertia (along Tx, Ty, Tz,
        Rx, Ry, Rz of its own axes) that its retained modes carry
        (:func:`flexsat.spacecraft.appendages.effective_mass_fractions`); empty without
        appendages.
    """

    modes: tuple[Mode, ...]
    coupling: np.ndarray
    groups: tuple[str, ...] = GROUPS
    effective: bool = False
    note: str | None = None
    name: str = ""
    retained: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def mode(self, name: str) -> Mode:
        """The mode called ``name``.

        Parameters
        ----------
        name : str
            E.g. ``"roll"``, ``"bending 1 antisymmetric"``.

        Returns
        -------
        Mode

        Raises
        ------
        KeyError
            When there is no such mode (the message lists them).
        """
        for m in self.modes:
            if m.name == name:
                return m
        raise KeyError(f"no mode named {name!r} (modes: {', '.join(m.name for m in self.modes)})")

    @property
    def group_coupling(self) -> np.ndarray:
        """Coupling between mode groups, shape (len(GROUPS), len(GROUPS)).

        Entry (i, j) is the largest energy share of coordinate group j among the modes whose
        dominant group is i (a row of zeros when there is no such mode): the off-diagonal
        entries say how strongly, at worst, the modes of one group move another group.
        """
        matrix = np.zeros((len(self.groups), len(self.groups)))
        for shares in self.coupling:
            i = int(np.argmax(shares))
            matrix[i] = np.maximum(matrix[i], shares)
        return matrix

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready document: ``{"name", "modes": [...], "coupling", "effective", "note"}``."""
        document: dict[str, Any] = {
            "name": self.name,
            "modes": [m.as_dict() for m in self.modes],
            "coupling": {
                "groups": list(self.groups),
                "modes": [m.name for m in self.modes],
                "shares": self.coupling.tolist(),
                "between_groups": self.group_coupling.tolist(),
            },
            "effective": self.effective,
        }
        if self.note:
            document["note"] = self.note
        if self.retained:
            document["retained_effective_mass"] = {
                "directions": list(PARTICIPATION_ROWS),
                "appendages": {name: list(v) for name, v in self.retained.items()},
            }
        return document

    def table(self) -> str:
        """The modes in the layout of the paper's Table 1 (plain text)."""
        rows = [("Dynamics", "Mode", "Eigenvalues", "Damping", "Natural frequency (rad/s)")]
        last_kind = None
        for m in self.modes:
            group = {"orbital": "Orbital modes", "bending": "Bending modes"}[m.kind]
            rows.append(
                (
                    group if m.kind != last_kind else "",
                    m.name,
                    _format_pair(m),
                    f"{_shown_damping(m):.2e}",
                    f"{m.natural_frequency:.3e}",
                )
            )
            last_kind = m.kind
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        lines = [
            "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
            for row in rows
        ]
        lines.insert(1, "  ".join("-" * w for w in widths))
        if self.retained:
            lines.append("")
            lines.append("Effective mass of the retained modes: share of each appendage's rigid")
            lines.append("mass and inertia about its interface, along its own axes")
            width = max(len(name) for name in self.retained)
            lines.append("  " + " " * width + "".join(f"{d:>8}" for d in PARTICIPATION_ROWS))
            for name, shares in self.retained.items():
                lines.append(f"  {name:<{width}}" + "".join(f"{v:8.1%}" for v in shares))
        if self.note:
            lines.append("")
            lines.append(f"Note: {self.note}.")
        return "\n".join(lines)


# Damping ratios below this are rounding noise of an undamped model's eigenvalues: tables
# print them as 0 (JSON keeps the computed values).
_NOISE = 1e-9


def _shown_damping(m: Mode) -> float:
    return 0.0 if abs(m.damping) < _NOISE else m.damping


def _format_pair(m: Mode) -> str:
    lam = m.eigenvalue
    if lam.imag > 0:
        if abs(m.damping) < _NOISE:
            return f"0 +- {lam.imag:.3e}i"
        return f"{lam.real:+.3e} +- {lam.imag:.3e}i"
    if np.isclose(m.partner.real, -lam.real, rtol=1e-6, atol=0.0):
        return f"+- {abs(lam.real):.3e}"
    return f"{lam.real:+.3e}, {m.partner.real:+.3e}"


def modes(
    a: np.ndarray,
    state_names: Sequence[str],
    coordinate_kinds: Sequence[str],
    *,
    mass: np.ndarray | None = None,
) -> tuple[tuple[Mode, ...], np.ndarray]:
    """Modes of a state matrix whose states are ``[q, q']``.

    Parameters
    ----------
    a : ndarray, shape (2 nq, 2 nq)
        State matrix (open or closed loop), 1/s.
    state_names : sequence of str
        The 2 nq state names; the first nq are the coordinates (e.g. ``"phi"``, ``"q1"``).
    coordinate_kinds : sequence of str
        Kind of each coordinate: one of :data:`GROUPS`.
    mass : ndarray, optional
        Mass matrix (nq, nq) or its diagonal (nq,): energy weights of the coordinates. The
        full matrix also gives the flexible coordinates' coupling to the attitude (its first
        three rows), which names a pair of appendages' modes symmetric when their momenta on
        the hub add up.

    Returns
    -------
    modes : tuple of Mode
        Orbital modes first (roll, pitch, yaw order), then flexible ones by natural frequency.
    coupling : ndarray, shape (n_modes, len(GROUPS))
        Energy share of each group in each mode.
    """
    a = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(a)):
        raise InputError("a: the state matrix has non-finite entries")
    nq = len(coordinate_kinds)
    if a.shape != (2 * nq, 2 * nq) or len(state_names) != 2 * nq:
        raise InputError(
            f"a has shape {a.shape}, state_names {len(state_names)} entries: need (2 nq, 2 nq) "
            f"and 2 nq names for nq = {nq} coordinate kinds"
        )
    for kind in coordinate_kinds:
        if kind not in GROUPS:
            raise InputError(f"coordinate kind {kind!r}: must be one of {', '.join(GROUPS)}")
    weights = np.ones(nq) if mass is None else np.asarray(mass, dtype=float)
    hub_coupling = None
    if weights.ndim == 2:
        hub_coupling = weights[:3]
        weights = np.diagonal(weights)
    eigenvalues, vectors = np.linalg.eig(a)
    scale = max(float(np.max(np.abs(eigenvalues))), 1.0)
    # Conjugates below the real axis are listed through their partner above it.
    tol = 1e-12 * scale
    energy = weights * np.abs(vectors[:nq, :].T) ** 2
    energy /= np.maximum(energy.sum(axis=1, keepdims=True), np.finfo(float).tiny)
    dominant = np.argmax(energy, axis=1)

    pairs: list[tuple[int, int]] = []
    real = [i for i in range(len(eigenvalues)) if abs(eigenvalues[i].imag) <= tol]
    for i in range(len(eigenvalues)):
        if eigenvalues[i].imag > tol:
            j = int(np.argmin(np.abs(eigenvalues - eigenvalues[i].conjugate())))
            pairs.append((i, j))
    # Real eigenvalues pair up with the one of the same dominant coordinate, largest first.
    by_coordinate: dict[int, list[int]] = {}
    for i in sorted(real, key=lambda i: -eigenvalues[i].real):
        by_coordinate.setdefault(int(dominant[i]), []).append(i)
    for members in by_coordinate.values():
        for k in range(0, len(members), 2):
            pairs.append((members[k], members[k + 1] if k + 1 < len(members) else members[k]))

    kinds = list(coordinate_kinds)
    coordinates = list(state_names[:nq])
    found = []
    for i, j in pairs:
        shares = np.array([energy[i][np.array(kinds) == g].sum() for g in GROUPS])
        lam = complex(eigenvalues[i])
        if abs(lam.imag) <= tol:
            lam = complex(lam.real, 0.0)
        frequency = abs(lam)
        vector = vectors[:, i] / np.linalg.norm(vectors[:, i])
        name, kind = _name(energy[i], kinds, coordinates, vector[:nq], hub_coupling)
        found.append(
            Mode(
                name=name,
                kind=kind,
                eigenvalue=lam,
                partner=complex(eigenvalues[j])
                if abs(eigenvalues[j].imag) > tol
                else complex(eigenvalues[j].real, 0.0),
                damping=-lam.real / frequency if frequency > 0 else float("nan"),
                natural_frequency=frequency,
                shares=shares,
                vector=vector,
            )
        )
    found = _assign_orbital(found)
    found.sort(
        key=lambda m: (
            m.kind != "orbital",
            AXES.index(m.name.split()[0]) if m.kind == "orbital" else 0,
            m.natural_frequency,
        )
    )
    found = _disambiguate(found)
    coupling = np.array([m.shares for m in found]).reshape(len(found), len(GROUPS))
    return tuple(found), coupling


def _name(
    energy: np.ndarray,
    kinds: list[str],
    coordinates: list[str],
    position: np.ndarray,
    hub_coupling: np.ndarray | None = None,
) -> tuple[str, str]:
    group_energy = {g: energy[np.array(kinds) == g].sum() for g in GROUPS}
    group = max(GROUPS, key=lambda g: group_energy[g])
    if group in AXES:
        return group, "orbital"
    members = [i for i, k in enumerate(kinds) if k == group]
    appendage = {i: _APPENDAGE_NAME.match(coordinates[i]) for i in members}
    owners: dict[str, float] = {}
    for i in members:
        owner = appendage[i].group(1) if appendage[i] else ""
        owners[owner] = owners.get(owner, 0.0) + energy[i]
    owner = max(owners, key=lambda o: owners[o])
    if owner:
        name = _appendage_mode_name(energy, members, appendage, owner, position, hub_coupling)
        return name, "bending"
    members = [i for i in members if not appendage[i]]
    # Mode index k of each panel coordinate: from its name, else its order within the panel.
    index: dict[int, tuple[str, int]] = {}
    counters: dict[str, int] = {}
    for i in members:
        match = _PANEL_NAME.match(coordinates[i])
        panel = match.group(1) if match else "?"
        counters[panel] = counters.get(panel, 0) + 1
        k = int(match.group(2)) if match and match.group(2) else counters[panel]
        index[i] = (panel, k)
    per_index: dict[int, float] = {}
    for i in members:
        per_index[index[i][1]] = per_index.get(index[i][1], 0.0) + energy[i]
    k = max(per_index, key=lambda k: per_index[k])
    name = f"{group} {k}"
    same_k = [i for i in members if index[i][1] == k]
    panels = {index[i][0] for i in same_k}
    if len(same_k) == 2 and len(panels) == 2:
        first, second = same_k
        phase = (position[first] * np.conj(position[second])).real
        name += " symmetric" if phase > 0 else " antisymmetric"
    return name, "bending"


# A mode's share that makes a second appendage's coordinate part of its name (a pair's mode).
_PAIR_SHARE = 0.2


def _appendage_mode_name(
    energy: np.ndarray,
    members: list[int],
    appendage: dict[int, re.Match | None],
    owner: str,
    position: np.ndarray,
    hub_coupling: np.ndarray | None,
) -> str:
    """``"<appendage> <label>"`` of the appendage coordinate holding most of the mode, e.g.
    ``"antenna mode 2"``; ``"<a>/<b> <label> symmetric"`` when a second appendage's coordinate
    of the same label holds a comparable share: symmetric when the two move the hub the same
    way (their momenta on it add up, as a pair of panels' symmetric mode), antisymmetric when
    they cancel; by the coordinates' phase without the coupling."""
    own = [i for i in members if appendage[i] and appendage[i].group(1) == owner]
    top = max(own, key=lambda i: energy[i])
    label = (appendage[top].group(2), appendage[top].group(3))
    total = sum(energy[i] for i in members)
    partners = [
        i
        for i in members
        if appendage[i]
        and appendage[i].group(1) != owner
        and (appendage[i].group(2), appendage[i].group(3)) == label
        and energy[i] >= _PAIR_SHARE * total
    ]
    text = f"{label[0]} {label[1]}"
    if len(partners) == 1:
        other = partners[0]
        pair = "/".join(sorted((owner, appendage[other].group(1))))
        phase = (position[top] * np.conj(position[other])).real
        if hub_coupling is not None:
            alignment = float(hub_coupling[:, top] @ hub_coupling[:, other])
            scale = float(
                np.linalg.norm(hub_coupling[:, top]) * np.linalg.norm(hub_coupling[:, other])
            )
            if abs(alignment) > 1e-9 * scale:
                phase *= np.sign(alignment)
        return f"{pair} {text} {'symmetric' if phase > 0 else 'antisymmetric'}"
    return f"{owner} {text}"


def _assign_orbital(found: list[Mode]) -> list[Mode]:
    """Give up to three orbital modes distinct axis names, by the largest total energy share.

    Two modes dominated by the same axis (e.g. the roll-yaw pairs of a gyroscopically coupled
    unstable spacecraft) are then called roll and yaw rather than yaw twice.
    """
    orbital = [i for i, m in enumerate(found) if m.kind == "orbital"]
    if not 1 < len(orbital) <= len(AXES):
        return found
    # The two halves of a quartet +-s +- jw have equal shares in exact arithmetic: with the
    # modes in a fixed eigenvalue order and the shares rounded, round-off in the
    # eigenvectors cannot swap the names between runs or machines.
    orbital.sort(key=lambda i: (found[i].eigenvalue.real, found[i].eigenvalue.imag))
    shares = np.round([found[i].shares[: len(AXES)] for i in orbital], 9)
    rows, cols = linear_sum_assignment(-shares)
    result = list(found)
    for r, c in zip(rows, cols, strict=True):
        result[orbital[r]] = Mode(**{**vars(found[orbital[r]]), "name": AXES[c]})
    return result


def _disambiguate(found: list[Mode]) -> list[Mode]:
    """Number repeated names (``"roll (2)"``) so that every mode has its own."""
    seen: dict[str, int] = {}
    result = []
    for m in found:
        seen[m.name] = seen.get(m.name, 0) + 1
        if seen[m.name] > 1:
            m = Mode(**{**vars(m), "name": f"{m.name} ({seen[m.name]})"})
        result.append(m)
    return result


def analyse(
    system: Spacecraft | control.StateSpace, coordinate_kinds: Sequence[str] | None = None
) -> ModalAnalysis:
    """Modal analysis of a spacecraft's linear model, or of any state-space system.

    Parameters
    ----------
    system : Spacecraft or control.StateSpace
        A spacecraft (its linearisation is analysed, energies weighted by its mass matrix), or a
        system with states ``[q, q']`` (e.g. a closed loop ``A + B K C``).
    coordinate_kinds : sequence of str, optional
        Kind of each coordinate of a ``StateSpace`` (default: from the state names, ``phi``,
        ``theta``, ``psi``, ``q...`` bending, ``r...`` torsion).

    Returns
    -------
    ModalAnalysis

    Examples
    --------
    >>> import flexsat
    >>> from flexsat import modal
    >>> from flexsat.study import bundled_example
    >>> analysis = modal.analyse(flexsat.load(bundled_example("paper.toml")))
    >>> [m.name for m in analysis.modes][:4]
    ['roll', 'pitch', 'yaw', 'bending 1 antisymmetric']
    >>> round(analysis.mode("bending 1 antisymmetric").natural_frequency, 1)
    27.7
    """
    from flexsat.spacecraft import Spacecraft
    from flexsat.spacecraft.appendages import effective_mass_fractions

    if isinstance(system, Spacecraft):
        a, _ = system.state_matrices()
        found, coupling = modes(a, system.state_names, system.coordinate_kinds, mass=system.mass)
        return ModalAnalysis(
            modes=found,
            coupling=coupling,
            effective=system.effective,
            note=system.note,
            name=system.name,
            retained={
                a.name: tuple(float(v) for v in effective_mass_fractions(a))
                for a in system.params.appendages
            },
        )
    names = list(system.state_labels)
    if coordinate_kinds is None:
        coordinate_kinds = [_kind_from_name(n) for n in names[: len(names) // 2]]
    found, coupling = modes(np.asarray(system.A), names, coordinate_kinds)
    return ModalAnalysis(modes=found, coupling=coupling, name=str(system.name or ""))


def _kind_from_name(name: str) -> str:
    kinds = {"phi": "roll", "theta": "pitch", "psi": "yaw"}
    if name in kinds:
        return kinds[name]
    if name.startswith("r"):
        return "torsion"
    if name.startswith("q"):
        return "bending"
    raise InputError(
        f"state {name!r}: cannot tell its coordinate kind from its name; pass coordinate_kinds"
    )


@dataclass(frozen=True, eq=False)
class ModalSweep:
    """The open-loop modes over the values of one parameter (e.g. a solar-array drive angle).

    Attributes
    ----------
    parameter : str
        The swept parameter, e.g. ``"array_left.angle"``.
    unit : str
        Its unit (``"deg"`` for a drive angle).
    values : ndarray, shape (n_values,)
        The values swept.
    analyses : tuple of ModalAnalysis
        The modal analysis at each value.
    """

    parameter: str
    unit: str
    values: np.ndarray
    analyses: tuple[ModalAnalysis, ...]

    @property
    def flexible_frequencies(self) -> np.ndarray:
        """Natural frequencies of the flexible modes by rank, rad/s, shape (n_values, n_flexible).

        Column j is the j-th lowest flexible mode at each value (modes can swap names as they
        move; ranks cannot).
        """
        return np.array(
            [
                sorted(m.natural_frequency for m in a.modes if m.kind != "orbital")
                for a in self.analyses
            ]
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"parameter", "unit", "values", "flexible_frequencies", "points"}``."""
        return {
            "parameter": self.parameter,
            "unit": self.unit,
            "values": self.values.tolist(),
            "flexible_frequencies": self.flexible_frequencies.tolist(),
            "points": [a.as_dict() for a in self.analyses],
        }

    def table(self) -> str:
        """Flexible natural frequencies (rad/s) by rank, one row per value (plain text)."""
        frequencies = self.flexible_frequencies
        head = f"{self.parameter} ({self.unit})"
        width = max(len(head), 10)
        ranks = "".join(f"{f'mode {j + 1}':>11}" for j in range(frequencies.shape[1]))
        lines = [f"{head:>{width}}{ranks}", "-" * (width + 11 * frequencies.shape[1])]
        for value, row in zip(self.values, frequencies, strict=True):
            lines.append(f"{value:>{width}.6g}" + "".join(f"{f:11.4g}" for f in row))
        lines.append("")
        lines.append("Flexible modes by rank, natural frequency in rad/s; the names at each")
        lines.append("value are in the JSON document (--json).")
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """Draw the flexible natural frequencies against the parameter.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on (default: a new figure).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.plotting import axes_grid

        figure, axes = axes_grid(ax, (1, 1), (7.0, 4.5))
        axis = axes[0, 0]
        frequencies = self.flexible_frequencies
        for j in range(frequencies.shape[1]):
            axis.plot(self.values, frequencies[:, j], marker=".", label=f"mode {j + 1}")
        axis.set_yscale("log")
        axis.set_xlabel(f"{self.parameter} ({self.unit})")
        axis.set_ylabel("natural frequency (rad/s)")
        axis.set_title(f"{self.analyses[0].name}: flexible modes over {self.parameter}")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7, ncol=2)
        return figure


def sweep(params: Any, parameter: str, values: Sequence[float]) -> ModalSweep:
    """Open-loop modal analysis of a spacecraft at each value of one parameter.

    Parameters
    ----------
    params : SpacecraftParams
        The nominal model.
    parameter : str
        A registered parameter (:data:`flexsat.spacecraft.PARAMETERS`) or an appendage's drive
        angle ``<appendage>.angle`` (degrees).
    values : sequence of float
        The values, in the parameter's unit.

    Returns
    -------
    ModalSweep

    Raises
    ------
    InputError
        For an unknown parameter, one the model does not have, or no values.

    Examples
    --------
    >>> import flexsat
    >>> from flexsat import modal
    >>> from flexsat.study import bundled_example
    >>> params = flexsat.load(bundled_example("modal_antenna.toml")).params
    >>> result = modal.sweep(params, "antenna.angle", [0.0, 90.0])
    >>> result.flexible_frequencies.shape
    (2, 10)
    """
    from flexsat.spacecraft import build, perturb
    from flexsat.spacecraft import parameter as lookup

    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        raise InputError(f"{parameter}: no values to sweep")
    entry = lookup(parameter)
    entry.get(params)
    analyses = tuple(analyse(build(perturb(params, {parameter: v}))) for v in values)
    return ModalSweep(parameter=parameter, unit=entry.unit, values=values, analyses=analyses)
