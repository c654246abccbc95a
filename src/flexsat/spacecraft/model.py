"""The :class:`Spacecraft`: matrices, nonlinear dynamics and linearisation of one model."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
from numpy.typing import ArrayLike

from flexsat.names import INPUT_NAMES, signal_names
from flexsat.spacecraft.assemble import (
    Matrices,
    coordinates,
    model_matrices,
    parts,
    physical_matrices,
)
from flexsat.spacecraft.dynamics import (
    DynamicsArrays,
    dynamics_arrays,
    nonlinear_dynamics,
    state_space,
)
from flexsat.spacecraft.params import SpacecraftParams, read_config
from flexsat.spacecraft.wheels import WheelArray

__all__ = ["EFFECTIVE_NOTE", "Spacecraft", "batch_arrays", "build", "load"]

EFFECTIVE_NOTE = (
    "calibrated model: the attitude stiffness, roll-yaw gyroscopic and attitude damping terms "
    "given in [calibration] are effective values, not physical orbit and inertia terms"
)
"""Said by every output of a model with ``[calibration]``."""


@dataclass(frozen=True, eq=False)
class Spacecraft:
    """A spacecraft model: ``M q'' + (D + G) q' + K q = F T`` and its nonlinear dynamics.

    Build one with :func:`build` or :func:`load`.

    Attributes
    ----------
    name : str
        Name from the config.
    params : SpacecraftParams
        The parameters it was built from.
    coordinates : tuple of str
        Generalised coordinates q, e.g. ``("phi", "theta", "psi", "q1", "r1", "q2", "r2")``.
    coordinate_kinds : tuple of str
        ``"roll"``, ``"pitch"``, ``"yaw"``, ``"bending"`` or ``"torsion"`` per coordinate.
    mass, damping, gyroscopic, stiffness : ndarray, shape (nq, nq)
        M (kg m^2, kg m, kg), D, G, K.
    input_matrix : ndarray, shape (nq, 3)
        Torque distribution F (wheel torques on the attitude rows).
    orbit_rate : float
        Orbit rate n, rad/s.
    effective : bool
        True when ``[calibration]`` replaced physical terms (see :data:`EFFECTIVE_NOTE`).
    wheels : WheelArray or None
        Reaction-wheel limits.
    arrays : DynamicsArrays
        Arrays behind :meth:`dynamics`, for :func:`flexsat.spacecraft.nonlinear_dynamics`.
    """

    name: str
    params: SpacecraftParams
    coordinates: tuple[str, ...]
    coordinate_kinds: tuple[str, ...]
    mass: np.ndarray
    damping: np.ndarray
    gyroscopic: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    orbit_rate: float
    effective: bool
    wheels: WheelArray | None
    arrays: DynamicsArrays

    @property
    def n_coordinates(self) -> int:
        """Number of generalised coordinates nq."""
        return len(self.coordinates)

    @property
    def state_names(self) -> tuple[str, ...]:
        """States ``x = [q, q']``: the coordinates, then ``<name>_dot``."""
        return (*self.coordinates, *(f"{c}_dot" for c in self.coordinates))

    @property
    def input_names(self) -> tuple[str, ...]:
        """Inputs: the wheel torques ``("Tx", "Ty", "Tz")``, N m."""
        return INPUT_NAMES

    @property
    def note(self) -> str | None:
        """What every output must say about this model (None for a physical model whose
        Earth-pointing attitude is an equilibrium)."""
        notes = []
        if self.effective:
            extra = self.params.calibration.note if self.params.calibration else None
            notes.append(f"{EFFECTIVE_NOTE} ({extra})" if extra else EFFECTIVE_NOTE)
        torque = float(np.linalg.norm(self.equilibrium_torque))
        if torque > 0:
            notes.append(
                "Earth-pointing is not an equilibrium of this model: its products of inertia "
                f"leave a gravity-gradient torque of {torque:.3g} N m there, which the linear "
                "model leaves out and the wheels must hold"
            )
        return "; ".join(notes) or None

    @property
    def equilibrium_torque(self) -> np.ndarray:
        """Torque on the body at rest in the Earth-pointing attitude, N m, shape (3,).

        ``n^2 (3 z x J z - y x J y)``: zero for a diagonal inertia J; products of inertia (an
        appendage off the body axes) leave it, and the wheels must hold it. Entries below
        1e-12 of ``n^2 max |J|`` (rounding) are 0.
        """
        n = self.orbit_rate
        inertia = self.mass[:3, :3]
        y, z = np.eye(3)[1], np.eye(3)[2]
        torque = n**2 * (3 * np.cross(z, inertia @ z) - np.cross(y, inertia @ y))
        noise = 1e-12 * n**2 * float(np.max(np.abs(inertia)))
        return np.where(np.abs(torque) > noise, torque, 0.0)

    def dynamics(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Nonlinear state derivative.

        Parameters
        ----------
        t : float
            Time, s (the dynamics are time-invariant).
        x : ndarray, shape (..., 2 nq)
            States ``[q, q']``, optional leading batch axes.
        u : ndarray, shape (..., 3)
            Wheel torques, N m.

        Returns
        -------
        ndarray, shape (..., 2 nq)
        """
        return nonlinear_dynamics(self.arrays, x, u)

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """A (2 nq, 2 nq) and B (2 nq, 3) of the linear model (the paper's eq. 25)."""
        return state_space(Matrices(self.mass, self.damping, self.gyroscopic, self.stiffness))

    def linearize(self) -> control.StateSpace:
        """Linear model about Earth-pointing, x = 0, u = 0.

        Returns
        -------
        control.StateSpace
            A, B as the paper's eq. 25, C = I, D = 0; states and outputs named
            :attr:`state_names` (an appendage's ``'.'`` shown as ``':'``,
            :func:`flexsat.names.signal_names`), inputs :attr:`input_names`. Equal to the
            Jacobian of :meth:`dynamics` at the origin.

        Examples
        --------
        >>> import flexsat
        >>> from flexsat.study import bundled_example
        >>> system = flexsat.load(bundled_example("paper.toml")).linearize()
        >>> system.nstates, system.input_labels
        (14, ['Tx', 'Ty', 'Tz'])
        """
        a, b = self.state_matrices()
        n = a.shape[0]
        return control.ss(
            a,
            b,
            np.eye(n),
            np.zeros((n, 3)),
            states=signal_names(self.state_names),
            inputs=list(self.input_names),
            outputs=signal_names(self.state_names),
            # python-control refuses a '.' in a system name; the spacecraft's name is any
            # TOML string (issue 12, item 8), so the system gets it with '.' shown as '_'.
            name=self.name.replace(".", "_"),
        )


def build(params: SpacecraftParams) -> Spacecraft:
    """Build the model of ``params``.

    Parameters
    ----------
    params : SpacecraftParams

    Returns
    -------
    Spacecraft
    """
    p = parts(params)
    physical = physical_matrices(p)
    model = model_matrices(params, physical)
    names, kinds = coordinates(params)
    nq = len(names)
    input_matrix = np.zeros((nq, 3))
    input_matrix[:3, :3] = np.eye(3)
    for array in (*vars(model).values(), input_matrix):
        array.flags.writeable = False
    return Spacecraft(
        name=params.name,
        params=params,
        coordinates=names,
        coordinate_kinds=kinds,
        mass=model.mass,
        damping=model.damping,
        gyroscopic=model.gyroscopic,
        stiffness=model.stiffness,
        input_matrix=input_matrix,
        orbit_rate=float(params.orbit.rate),
        effective=params.calibration is not None,
        wheels=params.wheels,
        arrays=dynamics_arrays(p, physical, model),
    )


def load(path: str | Path) -> Spacecraft:
    """Read a config and build its spacecraft: ``build(read_config(path).params)``.

    ``flexsat.load`` is this function; :func:`flexsat.study.load` also validates the other
    sections (design, simulation, robustness, campaign).

    Parameters
    ----------
    path : str or Path
        A TOML config.

    Returns
    -------
    Spacecraft

    Examples
    --------
    >>> import flexsat
    >>> from flexsat.study import bundled_example
    >>> sc = flexsat.load(bundled_example("paper.toml"))
    >>> sc.coordinates
    ('phi', 'theta', 'psi', 'q1', 'r1', 'q2', 'r2')
    >>> sc.mass.shape
    (7, 7)
    """
    return build(read_config(path).params)


def batch_arrays(
    params: SpacecraftParams, samples: Mapping[str, ArrayLike] | None = None
) -> DynamicsArrays:
    """Stacked :class:`DynamicsArrays` for samples of the parameters, without building models.

    Parameters
    ----------
    params : SpacecraftParams
        The nominal model.
    samples : mapping, optional
        Parameter name (:data:`flexsat.spacecraft.PARAMETERS`) to sampled values, e.g. (B,).

    Returns
    -------
    DynamicsArrays
        With the samples' shape as leading axes; same as stacking ``build(perturb(...)).arrays``
        sample by sample, at the cost of a few array operations.
    """
    p = parts(params, samples)
    physical = physical_matrices(p)
    return dynamics_arrays(p, physical, model_matrices(params, physical))
