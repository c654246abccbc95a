"""The ``[tune]`` section: what :func:`flexsat.tune.tune` improves once every requirement is met.

Every key is optional::

    [tune]
    objective = "gain_norm"          # "gain_norm" | "stability_margin" | "wheel_torque"
    seed = 0                         # the search's random choices (same seed, same search)
    finalists = 3                    # candidates given the expensive checks (mu, margins)
    max_speed = 3.0                  # fastest natural frequency tried / slowest allowed
    eigenvalue_tolerance = 0.02      # relative move of an eigenvalue no requirement bounds
    methods = ["robust", "projection", "parametric", "min_gain"]   # EA methods tried
    decoupling = "search"            # "search" the decoupling sets, or "keep" [design]'s
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from flexsat.config import reject_unknown, take_choice, take_float, take_int
from flexsat.ea import METHODS
from flexsat.errors import ConfigError

__all__ = ["DECOUPLING", "KEYS", "OBJECTIVES", "TuneOptions", "tune_options_from_config"]

OBJECTIVES: Mapping[str, str] = {
    "gain_norm": "min",
    "stability_margin": "max",
    "wheel_torque": "min",
}
"""Objective -> its sense. ``gain_norm``: ||K||_F (N m per state unit); ``stability_margin``:
the certified lower bound on the robust stability margin (computed for the finalists only);
``wheel_torque``: the largest peak wheel torque of the checked manoeuvres over its limit."""

DECOUPLING = ("search", "keep")
"""``decoupling``: search each axis's decoupling set, or keep the ``[design]``'s (e.g. to
compare the decoupling with the one-pass design's, rule for rule)."""

KEYS = (
    "objective",
    "seed",
    "finalists",
    "max_speed",
    "eigenvalue_tolerance",
    "methods",
    "decoupling",
)
"""The keys of ``[tune]``."""


@dataclass(frozen=True)
class TuneOptions:
    """The validated ``[tune]`` section.

    Attributes
    ----------
    objective : str
        One of :data:`OBJECTIVES`, improved among the designs that meet every requirement.
    seed : int
        Seed of the search's random choices (``--seed`` overrides it).
    finalists : int
        How many candidates that pass the cheap checks get the expensive ones (the certified
        robust stability margin, the loop margins).
    max_speed : float
        The natural frequency of an axis with a settling time requirement is searched from
        the slowest that meets it (omega_n = 4 / (zeta t_s)) up to ``max_speed`` times it.
    eigenvalue_tolerance : float
        An axis without settling time or overshoot requirement keeps its ``[design]``
        eigenvalue to within this relative distance |lambda - lambda_0| / |lambda_0|.
    methods : tuple of str
        The :func:`flexsat.ea.assign` methods tried (their free parameters are each method's:
        the fit, the condition number's or the gain norm's minimum).
    decoupling : str
        ``"search"``: each axis's decoupling set is searched; ``"keep"``: the ``[design]``'s,
        and no candidate whose largest coupling of those rules (EA's column of Table 3) is
        above the one-pass design's.
    """

    objective: str = "gain_norm"
    seed: int = 0
    finalists: int = 3
    max_speed: float = 3.0
    eigenvalue_tolerance: float = 0.02
    methods: tuple[str, ...] = METHODS
    decoupling: str = "search"


def tune_options_from_config(section: Mapping[str, Any], source: str | None = None) -> TuneOptions:
    """Validate a ``[tune]`` section.

    Parameters
    ----------
    section : mapping
        The section as read from TOML.
    source : str, optional
        The config file, for messages.

    Returns
    -------
    TuneOptions

    Raises
    ------
    ConfigError
        For an unknown key or a bad value; the message names ``tune.<key>`` and the value.

    Examples
    --------
    >>> tune_options_from_config({"objective": "wheel_torque", "seed": 7}).objective
    'wheel_torque'
    """
    path = "tune"
    reject_unknown(section, KEYS, path, source)
    methods = section.get("methods", list(METHODS))
    if (
        not isinstance(methods, list)
        or not methods
        or not all(isinstance(m, str) and m in METHODS for m in methods)
    ):
        raise ConfigError(
            f"{path}.methods",
            methods,
            f"must be a non-empty array of EA methods ({', '.join(METHODS)})",
            source,
        )
    return TuneOptions(
        objective=take_choice(
            section, "objective", tuple(OBJECTIVES), path, default="gain_norm", source=source
        ),
        seed=take_int(section, "seed", path, default=0, minimum=0, source=source),
        finalists=take_int(section, "finalists", path, default=3, minimum=1, source=source),
        max_speed=take_float(
            section, "max_speed", path, default=3.0, minimum=1.0, maximum=100.0, source=source
        ),
        eigenvalue_tolerance=take_float(
            section,
            "eigenvalue_tolerance",
            path,
            default=0.02,
            nonnegative=True,
            maximum=0.5,
            source=source,
        ),
        methods=tuple(dict.fromkeys(methods)),
        decoupling=take_choice(
            section, "decoupling", DECOUPLING, path, default="search", source=source
        ),
    )
