"""A small finite-element model of a clamped-free beam, for modal data independent of flexsat.

Euler-Bernoulli bending in the appendage's x-z and x-y planes (Hermite cubic elements, nodal
deflection and slope) and Saint-Venant torsion about x (linear elements), with an optional rigid
tip body. The beam stands out along x from the interface (node 0, clamped). Modes are
mass-normalised (``scipy.linalg.eigh``) and the participation factors are ``L = Phi^T M R`` with
``R`` the rigid motions of the nodes about the interface (rows Tx, Ty, Tz, Rx, Ry, Rz; axial
motion is not modelled, so ``Tx`` is zero).

``python tests/spacecraft/fe_beam.py`` writes the examples' modal data:
``examples/antenna_modes.csv`` from :func:`antenna` and ``examples/eosat_panel_modes.csv`` from
:func:`eosat_panel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@dataclass(frozen=True)
class FEModes:
    """Clamped modes: frequencies (rad/s), participation (6, n), kinds and ``rigid``: mass (kg),
    centre of mass along x (m), principal inertias about it (kg m^2)."""

    frequencies: np.ndarray
    participation: np.ndarray
    kinds: tuple[str, ...]
    rigid: np.ndarray


def _bending(length, ei, density, elements, tip_mass, tip_inertia, plane):
    """Clamped modes of one bending plane: 'z' (w, dw/dx; rigid Tz, Ry) or 'y' (v; Ty, Rz)."""
    h = length / elements
    k_e = (
        ei
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h**2, -6 * h, 4 * h**2],
            ]
        )
    )
    m_e = (
        density
        * h
        / 420
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h**2, 13 * h, -3 * h**2],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h**2, -22 * h, 4 * h**2],
            ]
        )
    )
    n = 2 * (elements + 1)
    k, m = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements):
        s = slice(2 * e, 2 * e + 4)
        k[s, s] += k_e
        m[s, s] += m_e
    m[-2, -2] += tip_mass
    m[-1, -1] += tip_inertia
    x = np.repeat(np.linspace(0.0, length, elements + 1), 2)
    slope = np.arange(n) % 2 == 1
    # A rotation theta about y moves a point at x by -theta x along z (slope -theta); about z by
    # +theta x along y.
    sign = -1.0 if plane == "z" else 1.0
    translation = np.where(slope, 0.0, 1.0)
    rotation = sign * np.where(slope, 1.0, x)
    return _modes(k, m, 2, np.column_stack([translation, rotation]), -2)


def _torsion(length, gj, polar_density, elements, tip_inertia):
    h = length / elements
    n = elements + 1
    k, m = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements):
        s = slice(e, e + 2)
        k[s, s] += gj / h * np.array([[1, -1], [-1, 1]])
        m[s, s] += polar_density * h / 6 * np.array([[2, 1], [1, 2]])
    m[-1, -1] += tip_inertia
    return _modes(k, m, 1, np.ones((n, 1)), -1)


def _modes(k, m, clamped, rigid, tip):
    free = slice(clamped, None)
    w2, phi = scipy.linalg.eigh(k[free, free], m[free, free])
    # Each mode's sign fixed (tip deflection or twist positive), whatever the LAPACK.
    phi = phi * np.sign(phi[tip])
    shapes = np.zeros((k.shape[0], len(w2)))
    shapes[free] = phi
    return np.sqrt(w2), shapes.T @ m @ rigid, rigid.T @ m @ rigid


def clamped_beam(
    length: float,
    mass: float,
    width: float,
    bending_stiffness: float,
    torsional_stiffness: float,
    *,
    lateral_stiffness: float | None = None,
    tip_mass: float = 0.0,
    tip_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0),
    elements: int = 40,
    bending: int = 1,
    lateral: int = 0,
    torsion: int = 1,
) -> FEModes:
    """The lowest modes of a uniform clamped-free beam (plate of ``width`` in the x-y plane).

    Parameters
    ----------
    length, mass, width : float
        m, kg, m.
    bending_stiffness, torsional_stiffness : float
        EI about y (out-of-plane bending along z) and GJ, N m^2.
    lateral_stiffness : float, optional
        EI about z (in-plane bending along y); needed when ``lateral`` > 0.
    tip_mass, tip_inertia : float, tuple
        A rigid body at the tip (kg; kg m^2 about x, y, z at the tip).
    elements : int
        Elements per model (the torsion model gets four times as many, linear elements).
    bending, lateral, torsion : int
        Modes kept of each family; the modes are sorted by frequency.

    Returns
    -------
    FEModes
    """
    density = mass / length
    polar = density * width**2 / 12
    found = []
    w, l_b, _ = _bending(
        length, bending_stiffness, density, elements, tip_mass, tip_inertia[1], "z"
    )
    for i in range(bending):
        found.append((w[i], {2: l_b[i, 0], 4: l_b[i, 1]}, "bending"))
    if lateral:
        w, l_l, _ = _bending(
            length, lateral_stiffness, density, elements, tip_mass, tip_inertia[2], "y"
        )
        for i in range(lateral):
            found.append((w[i], {1: l_l[i, 0], 5: l_l[i, 1]}, "bending"))
    w, l_t, _ = _torsion(length, torsional_stiffness, polar, 4 * elements, tip_inertia[0])
    for i in range(torsion):
        found.append((w[i], {3: l_t[i, 0]}, "torsion"))
    found.sort(key=lambda f: f[0])
    participation = np.zeros((6, len(found)))
    for j, (_, entries, _) in enumerate(found):
        for row, value in entries.items():
            participation[row, j] = value
    total = mass + tip_mass
    centre = (mass * length / 2 + tip_mass * length) / total
    ic_y = mass * length**2 / 12 + mass * (length / 2 - centre) ** 2
    ic_y += tip_mass * (length - centre) ** 2
    inertia = np.diag(
        [polar * length + tip_inertia[0], ic_y + tip_inertia[1], ic_y + tip_inertia[2]]
    )
    rigid = np.zeros((6, 6))
    rigid[:3, :3] = total * np.eye(3)
    rigid[3:, 3:] = inertia
    return FEModes(
        frequencies=np.array([f[0] for f in found]),
        participation=participation,
        kinds=tuple(f[2] for f in found),
        rigid=np.array([total, centre, *np.diagonal(inertia)]),
    )


def antenna() -> FEModes:
    """The example's antenna: a 1.2 m, 1.5 kg boom (EI 900 / 1100 N m^2, GJ 700 N m^2, 0.1 m
    wide) carrying a 2 kg dish at its tip (0.15 / 0.08 / 0.08 kg m^2): two bending modes in each
    plane and two torsion modes."""
    return clamped_beam(
        1.2,
        1.5,
        0.1,
        900.0,
        700.0,
        lateral_stiffness=1100.0,
        tip_mass=2.0,
        tip_inertia=(0.15, 0.08, 0.08),
        bending=2,
        lateral=2,
        torsion=2,
    )


def eosat_panel() -> FEModes:
    """A panel of examples/eosat.toml (5 m, 12 kg, 1.5 m wide, EI 273 N m^2, GJ 420 N m^2):
    four bending and two torsion modes."""
    return clamped_beam(5.0, 12.0, 1.5, 273.0, 420.0, bending=4, torsion=2)


def write_csv(path: Path, modes: FEModes, what: str, inertia_z: float | None = None) -> None:
    """Write FE modes as a flexsat modal CSV, with a comment saying what they are.

    ``inertia_z`` replaces the rigid inertia about z in the comment (a plate's in-plane width
    term, which the beam model leaves out).
    """
    mass, centre, ixx, iyy, izz = modes.rigid
    izz = izz if inertia_z is None else inertia_z
    lines = [
        f"# Clamped modes of {what}, by tests/spacecraft/fe_beam.py",
        "# (Euler-Bernoulli elements), mass-normalised, about the interface in its own axes.",
        f"# Rigid: mass {mass:.6g} kg, centre of mass {centre:.6g} m along x, principal inertias",
        f"# about it {ixx:.6g}, {iyy:.6g}, {izz:.6g} kg m^2.",
        "frequency_hz,damping_ratio,kind,Tx,Ty,Tz,Rx,Ry,Rz",
    ]
    for f, kind, column in zip(modes.frequencies, modes.kinds, modes.participation.T, strict=True):
        values = ",".join(f"{v:.9e}" for v in column)
        lines.append(f"{f / (2 * math.pi):.9e},0.005,{kind},{values}")
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    write_csv(
        EXAMPLES / "antenna_modes.csv", antenna(), "the example antenna (a 1.2 m boom, 2 kg dish)"
    )
    write_csv(
        EXAMPLES / "eosat_panel_modes.csv",
        eosat_panel(),
        "an eosat solar panel (5 m, 12 kg)",
        inertia_z=25.0 + 12.0 * 1.5**2 / 12,
    )
