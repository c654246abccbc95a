"""Mass, damping, gyroscopic and stiffness matrices, for one spacecraft or thousands of samples.

Generalised coordinates ``q = [phi, theta, psi, <panel 1 bending...>, <panel 1 torsion...>,
<panel 2 ...>]`` and ``M q'' + (D + G) q' + K q = F T`` with the wheel torques ``T`` on the three
attitude rows (``F = [I3; 0]``).

Geometry: panels lie in the body x-y plane, bend out of plane (z) and twist about their long
axis. In the paper's layout they stand out along +y and -y (the pitch axis, normal to the orbit
plane), so bending couples to roll and torsion to pitch; panels along +x or -x bend about pitch
and twist about roll. A panel's bending coordinate is positive when its tip moves the way a
positive rotation about the coupled axis moves it (for a y panel: +z for +y, -z for -y) and its
torsion coordinate is a twist about the positive body axis, so opposite panels couple to the hub
with the same sign (the paper's ``Q_X1``, ``Q_X2``). The hub's centre is taken as the
spacecraft's centre of mass (exact for symmetric pairs of panels).

The attitude terms are the linearisation of :func:`flexsat.spacecraft.dynamics.nonlinear_dynamics`
about Earth-pointing (orbit frame: x along track, y normal to the orbit, z to Earth's centre)
with the total inertia ``J`` (hub + panels): for a diagonal J these are the standard equations

    Jx phi'' + 4 n^2 (Jy - Jz) phi - n (Jx - Jy + Jz) psi' = Tx
    Jy theta'' + 3 n^2 (Jx - Jz) theta = Ty
    Jz psi'' + n^2 (Jy - Jx) psi + n (Jx - Jy + Jz) phi' = Tz

plus the panel couplings in M and the gyroscopic coupling ``n Q_X`` between bending and yaw.

Every function takes optional ``samples``: arrays of values of registered parameters
(:mod:`flexsat.spacecraft.parameters`) that replace the nominal ones; the matrices then carry
the samples' shape as leading axes. The modal integrals depend only on the number of modes, so a
batch costs a few array operations.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from flexsat.errors import InputError
from flexsat.names import AXES
from flexsat.spacecraft.appendages import appendage_blocks
from flexsat.spacecraft.modes import mode_integrals
from flexsat.spacecraft.parameters import apply_samples
from flexsat.spacecraft.params import SpacecraftParams

__all__ = [
    "Matrices",
    "Parts",
    "coordinates",
    "matrices",
    "model_matrices",
    "parts",
    "physical_matrices",
]

_E_Y = np.array([0.0, 1.0, 0.0])
_E_Z = np.array([0.0, 0.0, 1.0])


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v x]`` of vectors ``v`` (..., 3), shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    zero = np.zeros(v.shape[:-1])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [
            np.stack([zero, -z, y], axis=-1),
            np.stack([z, zero, -x], axis=-1),
            np.stack([-y, x, zero], axis=-1),
        ],
        axis=-2,
    )


_SKEW_Y = _skew(_E_Y)
_SKEW_Z = _skew(_E_Z)


@dataclass(frozen=True, eq=False)
class Parts:
    """The physical building blocks of the dynamics (leading batch axes ``...``).

    Attributes
    ----------
    rate : ndarray, shape (...)
        Orbit rate n, rad/s.
    inertia : ndarray, shape (..., 3, 3)
        Total inertia J of the undeformed spacecraft, kg m^2.
    coupling : ndarray, shape (..., 3, nf)
        Rigid-flexible coupling P (top-right block of M): ``h = J omega + P eta'``.
    flex_mass, flex_damping, flex_stiffness : ndarray, shape (..., nf, nf)
        Panel blocks of M, D and K (clamped panels).
    """

    rate: np.ndarray
    inertia: np.ndarray
    coupling: np.ndarray
    flex_mass: np.ndarray
    flex_damping: np.ndarray
    flex_stiffness: np.ndarray


@dataclass(frozen=True, eq=False)
class Matrices:
    """``M q'' + (D + G) q' + K q = F T`` (leading batch axes ``...``).

    Attributes
    ----------
    mass, damping, gyroscopic, stiffness : ndarray, shape (..., nq, nq)
        M (kg m^2, kg m, kg), D (symmetric), G (skew for the physical model), K.
    """

    mass: np.ndarray
    damping: np.ndarray
    gyroscopic: np.ndarray
    stiffness: np.ndarray


def coordinates(params: SpacecraftParams) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Coordinate names and kinds of a model.

    Parameters
    ----------
    params : SpacecraftParams
        The model.

    Panel ``i`` (1-based, config order) has bending coordinates ``q<i>`` and torsion ``r<i>``
    (the paper's names) when it has one mode of the kind, ``q<i>_<k>`` / ``r<i>_<k>`` otherwise.
    The appendages' coordinates follow, ``<name>.mode<k>`` (modal) or ``<name>.bending<k>``,
    ``<name>.torsion<k>`` (beams).

    Returns
    -------
    names, kinds : tuple of str
        ``("phi", "theta", "psi", ...)`` and ``("roll", "pitch", "yaw", "bending", ...)``.
    """
    if params.structure is not None:
        return params.structure.coordinates, params.structure.kinds
    names = ["phi", "theta", "psi"]
    kinds = list(AXES)
    for i, panel in enumerate(params.panels, start=1):
        for letter, kind, count in (
            ("q", "bending", panel.bending_modes),
            ("r", "torsion", panel.torsion_modes),
        ):
            for k in range(1, count + 1):
                names.append(f"{letter}{i}" if count == 1 else f"{letter}{i}_{k}")
                kinds.append(kind)
    for appendage in params.appendages:
        names += appendage.coordinates
        kinds += appendage.kinds
    return tuple(names), tuple(kinds)


def parts(params: SpacecraftParams, samples: Mapping[str, ArrayLike] | None = None) -> Parts:
    """Physical building blocks, for the nominal parameters or for samples of them.

    Parameters
    ----------
    params : SpacecraftParams
        The nominal model.
    samples : mapping, optional
        Parameter name (:data:`flexsat.spacecraft.PARAMETERS`) to values (any shape; the
        shapes broadcast).

    Returns
    -------
    Parts
        With the samples' broadcast shape as leading axes.
    """
    if params.structure is not None and set(samples or ()) - {"orbit.rate"}:
        raise InputError("a [structure] model has only orbit.rate to vary")
    # The samples sit in the parameters' fields (arrays); every field is broadcast to their shape.
    params, shape = apply_samples(params, samples)
    rate = np.broadcast_to(params.orbit.rate, shape).astype(float)
    if params.structure is not None:
        s = params.structure
        n = 3
        return Parts(
            rate=rate,
            inertia=np.broadcast_to(s.mass[:n, :n], (*shape, n, n)),
            coupling=np.broadcast_to(s.mass[:n, n:], (*shape, n, s.mass.shape[0] - n)),
            flex_mass=np.broadcast_to(s.mass[n:, n:], (*shape, *s.mass[n:, n:].shape)),
            flex_damping=np.broadcast_to(s.damping[n:, n:], (*shape, *s.mass[n:, n:].shape)),
            flex_stiffness=np.broadcast_to(s.stiffness[n:, n:], (*shape, *s.mass[n:, n:].shape)),
        )

    def value(field: ArrayLike) -> np.ndarray:
        return np.broadcast_to(field, shape).astype(float)

    # Total principal inertias: the hub's, plus each panel's below.
    total = [value(inertia) for inertia in params.hub.inertia]
    nf = sum(p.bending_modes + p.torsion_modes for p in params.panels)
    nf += sum(a.n_modes for a in params.appendages)
    coupling = np.zeros((*shape, 3, nf))
    flex_mass = np.zeros((*shape, nf, nf))
    flex_damping = np.zeros((*shape, nf, nf))
    flex_stiffness = np.zeros((*shape, nf, nf))
    offset = 0
    for panel in params.panels:
        mass = value(panel.mass)[..., None]
        length = value(panel.length)[..., None]
        width = value(panel.width)[..., None]
        ei = value(panel.bending_stiffness)[..., None, None]
        gj = value(panel.torsional_stiffness)[..., None, None]
        zeta = value(panel.damping_ratio)[..., None]
        r0 = panel.root_offset
        nb, nt = panel.bending_modes, panel.torsion_modes
        modes = mode_integrals(nb, nt)
        # Line density rho = mass / L; torsional inertia per length j = rho width^2 / 12.
        twist_inertia = mass * width**2 / 12  # j L, kg m^2
        b = slice(offset, offset + nb)
        t = slice(offset + nb, offset + nb + nt)
        flex_mass[..., b, b] = mass[..., None] * modes.bending_mass
        flex_stiffness[..., b, b] = ei / length[..., None] ** 3 * modes.bending_stiffness
        # A panel along y bends about x (roll) and twists about y (pitch); one along x bends
        # about y and twists about x.
        along, across = (1, 0) if panel.side[1] == "y" else (0, 1)
        coupling[..., across, b] = mass * (r0 * modes.bending_first + length * modes.bending_moment)
        flex_mass[..., t, t] = twist_inertia[..., None] * modes.torsion_mass
        flex_stiffness[..., t, t] = gj / length[..., None] * modes.torsion_stiffness
        coupling[..., along, t] = twist_inertia * modes.torsion_first
        # The exact clamped-free shapes are orthogonal: each coordinate is a clamped panel mode,
        # damped by 2 zeta sqrt(k m).
        block = slice(offset, offset + nb + nt)
        diag_m = np.diagonal(flex_mass[..., block, block], axis1=-2, axis2=-1)
        diag_k = np.diagonal(flex_stiffness[..., block, block], axis1=-2, axis2=-1)
        index = np.arange(offset, offset + nb + nt)
        flex_damping[..., index, index] = 2 * zeta * np.sqrt(diag_m * diag_k)
        # About the axis across the panel (in its plane) and about its long axis.
        bending = mass[..., 0] * (r0**2 + r0 * length[..., 0] + length[..., 0] ** 2 / 3)
        twist = twist_inertia[..., 0]
        total[across] = total[across] + bending
        total[along] = total[along] + twist
        total[2] = total[2] + bending + twist
        offset += nb + nt
    inertia = np.zeros((*shape, 3, 3))
    for i in range(3):
        inertia[..., i, i] = total[i]
    for appendage in params.appendages:
        blocks = appendage_blocks(appendage)
        index = np.arange(offset, offset + appendage.n_modes)
        inertia = inertia + blocks.inertia
        coupling[..., :, index] = blocks.coupling
        flex_mass[..., index, index] = blocks.mass
        flex_damping[..., index, index] = blocks.damping
        flex_stiffness[..., index, index] = blocks.stiffness
        offset += appendage.n_modes
    return Parts(
        rate=rate,
        inertia=inertia,
        coupling=coupling,
        flex_mass=flex_mass,
        flex_damping=flex_damping,
        flex_stiffness=flex_stiffness,
    )


def physical_matrices(p: Parts) -> Matrices:
    """Linearised M, D, G, K of the physical nonlinear dynamics about Earth-pointing.

    Parameters
    ----------
    p : Parts
        Building blocks (any leading batch axes).

    Returns
    -------
    Matrices
        G is the skew part and D the symmetric part of the velocity coefficients.

    Notes
    -----
    With ``omega = W(e) e' - n c2(e)`` (``c2`` the orbit normal and ``c3`` the nadir in body
    axes), the perturbations about Earth-pointing are ``d c2 = [y x] e``, ``d c3 = [z x] e``,
    ``d omega = e' - n [y x] e`` and ``d omega' = e'' - n [y x] e'``, so, with
    ``Omega = n [J y x] - n [y x] J``:

    * velocity terms ``C_ee = -n J [y x] + Omega``, ``C_e,eta = -n [y x] P``,
      ``C_eta,e = -n P^T [y x]``, ``C_eta,eta = D_flex``;
    * stiffness ``K_ee = -n Omega [y x] - 3 n^2 ([z x] J - [J z x]) [z x]``.
    """
    n = p.rate[..., None, None]
    J, P = p.inertia, p.coupling
    nf = P.shape[-1]
    shape = p.rate.shape
    omega = n * (_skew(J @ _E_Y) - _SKEW_Y @ J)
    c_ee = -n * J @ _SKEW_Y + omega
    c_ef = -n * _SKEW_Y @ P
    c_fe = -n * np.swapaxes(P, -1, -2) @ _SKEW_Y
    k_ee = -n * omega @ _SKEW_Y - 3 * n**2 * (_SKEW_Z @ J - _skew(J @ _E_Z)) @ _SKEW_Z

    mass = _blocks(J, P, np.swapaxes(P, -1, -2), p.flex_mass)
    velocity = _blocks(c_ee, c_ef, c_fe, p.flex_damping)
    zeros = np.zeros((*shape, 3, nf))
    stiffness = _blocks(k_ee, zeros, np.swapaxes(zeros, -1, -2), p.flex_stiffness)
    velocity_t = np.swapaxes(velocity, -1, -2)
    return Matrices(
        mass=mass,
        damping=(velocity + velocity_t) / 2,
        gyroscopic=(velocity - velocity_t) / 2,
        stiffness=stiffness,
    )


def _blocks(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The block matrix ``[[a, b], [c, d]]`` over common leading axes."""
    shape = np.broadcast_shapes(a.shape[:-2], b.shape[:-2], c.shape[:-2], d.shape[:-2])
    k = a.shape[-1]
    n = k + d.shape[-1]
    # Filling a preallocated array is several times faster than concatenating broadcast views.
    out = np.empty((*shape, n, n))
    out[..., :k, :k] = a
    out[..., :k, k:] = b
    out[..., k:, :k] = c
    out[..., k:, k:] = d
    return out


def model_matrices(params: SpacecraftParams, physical: Matrices) -> Matrices:
    """The model's M, D, G, K: the physical ones, or the ``[structure]`` ones, calibrated.

    Parameters
    ----------
    params : SpacecraftParams
        The model (its ``structure`` and ``calibration``).
    physical : Matrices
        :func:`physical_matrices` of its parts (leading batch axes allowed).

    Returns
    -------
    Matrices
    """
    shape = physical.mass.shape
    cal = params.calibration
    if params.structure is None and cal is None:
        return physical

    def given(matrix: np.ndarray) -> np.ndarray:
        return np.broadcast_to(matrix, shape).copy()

    if params.structure is not None:
        s = params.structure
        result = [given(s.mass), given(s.damping), given(s.gyroscopic), given(s.stiffness)]
    else:
        # M is never calibrated: share it; copy only what the calibration overwrites.
        result = [
            physical.mass,
            physical.damping.copy(),
            physical.gyroscopic.copy(),
            physical.stiffness.copy(),
        ]
    if cal is not None:
        _, damping, gyroscopic, stiffness = result
        if cal.stiffness is not None:
            stiffness[..., :3, :3] = np.diag(cal.stiffness)
        if cal.gyroscopic is not None:
            gyroscopic[..., :3, :3] = cal.gyroscopic * np.array(
                [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
            )
        if cal.damping is not None:
            damping[..., :3, :3] = np.diag(cal.damping)
    return Matrices(*result)


def matrices(params: SpacecraftParams, samples: Mapping[str, ArrayLike] | None = None) -> Matrices:
    """M, D, G, K of a model, for its nominal parameters or stacked over samples.

    Parameters
    ----------
    params : SpacecraftParams
        The nominal model.
    samples : mapping, optional
        Parameter name (:data:`flexsat.spacecraft.PARAMETERS`) to sampled values, e.g.
        arrays of shape (B,).

    Returns
    -------
    Matrices
        Shape (*samples shape, nq, nq); calibrated terms replace the physical ones.

    Examples
    --------
    >>> import numpy as np
    >>> from flexsat.spacecraft import read_config
    >>> from flexsat.study import bundled_example
    >>> params = read_config(bundled_example("paper.toml")).params
    >>> rng = np.random.default_rng(1)
    >>> m = matrices(params, {"hub.inertia.x": rng.normal(14.11, 0.5, 10_000)})
    >>> m.stiffness.shape
    (10000, 7, 7)
    """
    return model_matrices(params, physical_matrices(parts(params, samples)))
