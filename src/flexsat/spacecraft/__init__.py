"""Spacecraft model: parameters from TOML, assumed modes, appendages' modal data, M, D, G, K,
nonlinear dynamics.

``read_config`` validates a config, ``build`` makes a :class:`Spacecraft` of its parameters
(``flexsat.load`` does both), ``perturb`` changes physical parameters (the registry of
:mod:`~flexsat.spacecraft.parameters`: ``PARAMETERS``, ``register``), and ``matrices`` /
``batch_arrays`` build the matrices or the dynamics arrays of many sampled models at once.
"""

from __future__ import annotations

from flexsat.spacecraft.appendages import (
    Appendage,
    appendage_blocks,
    beam_appendage,
    effective_mass_fractions,
)
from flexsat.spacecraft.assemble import Matrices, matrices
from flexsat.spacecraft.calibrate import OrbitRates, orbital_calibration, required_orbit_rates
from flexsat.spacecraft.dynamics import (
    DynamicsArrays,
    nonlinear_dynamics,
    stack_arrays,
    state_space,
)
from flexsat.spacecraft.modal_files import ModalData, read_modal_data
from flexsat.spacecraft.model import EFFECTIVE_NOTE, Spacecraft, batch_arrays, build, load
from flexsat.spacecraft.parameters import (
    PARAMETERS,
    REGISTRY,
    Parameter,
    parameter,
    perturb,
    register,
    unregister,
)
from flexsat.spacecraft.params import (
    Calibration,
    Config,
    HubParams,
    OrbitParams,
    PanelParams,
    SpacecraftParams,
    StructureParams,
    WheelParams,
    circular_orbit_rate,
    parse_config,
    read_config,
)
from flexsat.spacecraft.wheels import WheelArray, pyramid_axes, wheels_from_config

__all__ = [
    "EFFECTIVE_NOTE",
    "PARAMETERS",
    "REGISTRY",
    "Appendage",
    "Calibration",
    "Config",
    "DynamicsArrays",
    "HubParams",
    "Matrices",
    "ModalData",
    "OrbitParams",
    "OrbitRates",
    "PanelParams",
    "Parameter",
    "Spacecraft",
    "SpacecraftParams",
    "StructureParams",
    "WheelArray",
    "WheelParams",
    "appendage_blocks",
    "batch_arrays",
    "beam_appendage",
    "build",
    "circular_orbit_rate",
    "effective_mass_fractions",
    "load",
    "matrices",
    "nonlinear_dynamics",
    "orbital_calibration",
    "parameter",
    "parse_config",
    "perturb",
    "pyramid_axes",
    "read_config",
    "read_modal_data",
    "register",
    "required_orbit_rates",
    "stack_arrays",
    "state_space",
    "unregister",
    "wheels_from_config",
]
