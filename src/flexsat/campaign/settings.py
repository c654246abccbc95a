"""The ``[campaign]`` section: samples, seed, what to compute, parameter spreads, requirements.

Each parameter (a name of the registry, :data:`flexsat.spacecraft.PARAMETERS`) gets a
distribution, in its own units or as factors of its nominal value (``relative``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from flexsat.campaign.sampling import (
    Distribution,
    Normal,
    TruncatedNormal,
    Uniform,
    parse_distribution,
)
from flexsat.config import (
    reject_unknown,
    take_bool,
    take_choice,
    take_float,
    take_int,
    take_table,
)
from flexsat.errors import ConfigError, InputError
from flexsat.spacecraft import REGISTRY, SpacecraftParams, parameter

__all__ = [
    "COMPUTE",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_REPORT_SAMPLES",
    "CampaignSettings",
    "ParameterSpread",
    "Requirements",
    "absolute_distributions",
    "parse_campaign",
]


COMPUTE = ("eigenvalues", "manoeuvre")
"""What each sample computes."""

DEFAULT_CHUNK_SIZE = {"eigenvalues": 5_000, "manoeuvre": 500}
"""Samples per chunk when ``[campaign]`` does not say: a chunk is one vectorised batch."""

DEFAULT_REPORT_SAMPLES = {"eigenvalues": 10_000, "manoeuvre": 2_000}
"""Samples of the campaign that ``flexsat run`` puts in its report when ``[campaign]
report_samples`` does not say. Measured in the study (one process, idle machine): eosat's
10,000 eigenvalue samples 2.1 s, paper's 2,000 manoeuvres 5.8 s (all 10,000: 19.9 s, twice that
on a loaded machine); ``flexsat campaign`` runs all ``samples``."""


@dataclass(frozen=True)
class ParameterSpread:
    """The distribution of one parameter.

    Attributes
    ----------
    distribution : Distribution
        In the parameter's units, or as factors of its nominal value when ``relative``.
    relative : bool
        True when the distribution's values multiply the nominal value.
    """

    distribution: Distribution
    relative: bool = False


@dataclass(frozen=True)
class Requirements:
    """What every sample must meet; ``None`` leaves a requirement out.

    A sample always needs a stable closed loop (every eigenvalue's real part < 0).

    Attributes
    ----------
    min_attitude_damping : float or None
        Smallest damping ratio allowed for the attitude modes (1).
    min_panel_damping : float or None
        Smallest damping ratio allowed for the panel modes (1).
    max_settling_time : float or None
        Longest 2 % settling time of the manoeuvre (s).
    max_overshoot : float or None
        Largest overshoot of the stepped axis, % of the step (%).
    max_deflection : float or None
        Largest panel deflection during the manoeuvre (m).
    max_coupling : float or None
        Largest cross-axis coupling: peak of the other axes over the step size (1).
    """

    min_attitude_damping: float | None = None
    min_panel_damping: float | None = None
    max_settling_time: float | None = None
    max_overshoot: float | None = None
    max_deflection: float | None = None
    max_coupling: float | None = None

    @property
    def need_manoeuvre(self) -> tuple[str, ...]:
        """The requirements set that only a manoeuvre can check."""
        return tuple(
            name
            for name in ("max_settling_time", "max_overshoot", "max_deflection", "max_coupling")
            if getattr(self, name) is not None
        )


@dataclass(frozen=True)
class CampaignSettings:
    """The ``[campaign]`` section.

    Attributes
    ----------
    samples : int
        Number of samples (``--samples`` overrides it).
    seed : int
        Seed of every sample's random stream.
    compute : str
        ``"eigenvalues"`` or ``"manoeuvre"``.
    chunk_size : int
        Samples per chunk (one file of the dataset, one vectorised batch).
    parameters : mapping of str to ParameterSpread
        Per parameter name of :data:`flexsat.spacecraft.PARAMETERS`.
    requirements : Requirements
    dt : float
        Output interval of the manoeuvres, on which their metrics are taken (s).
    rtol, atol : float
        Tolerances of the manoeuvres' integrator: looser than a single simulation's, since
        metrics to 1e-6 need no 1e-9 trajectories.
    report_samples : int or None
        Samples of the campaign in ``flexsat run``'s report (None: see
        :attr:`study_samples`).
    """

    samples: int
    seed: int
    compute: str
    chunk_size: int
    parameters: Mapping[str, ParameterSpread]
    requirements: Requirements = field(default_factory=Requirements)
    dt: float = 0.5
    rtol: float = 1e-6
    atol: float = 1e-8
    report_samples: int | None = None

    @property
    def study_samples(self) -> int:
        """Samples the study's report runs: the first ``report_samples`` (default
        :data:`DEFAULT_REPORT_SAMPLES` of ``compute``) of the campaign, at most ``samples``.

        The sample seeds do not depend on the count, so they are the first samples of the
        whole campaign (sample ``i`` is the same in both).
        """
        cap = (
            DEFAULT_REPORT_SAMPLES[self.compute]
            if self.report_samples is None
            else self.report_samples
        )
        return min(self.samples, cap)


def parse_campaign(section: Mapping[str, Any], source: str | None = None) -> CampaignSettings:
    """Validate the ``[campaign]`` section of a config.

    Parameters
    ----------
    section : mapping
        The section's table, e.g. ``read_config(path).sections["campaign"]``.
    source : str, optional
        The config file, for messages.

    Returns
    -------
    CampaignSettings

    Raises
    ------
    ConfigError
        Naming the key and value of the first problem found.
    """
    path = "campaign"
    reject_unknown(
        section,
        (
            "samples",
            "seed",
            "compute",
            "chunk_size",
            "parameters",
            "requirements",
            "dt",
            "rtol",
            "atol",
            "report_samples",
        ),
        path,
        source,
    )
    samples = take_int(section, "samples", path, default=1000, minimum=1, source=source)
    seed = take_int(section, "seed", path, minimum=0, source=source)
    compute = take_choice(section, "compute", COMPUTE, path, default="eigenvalues", source=source)
    chunk_size = take_int(
        section, "chunk_size", path, default=DEFAULT_CHUNK_SIZE[compute], minimum=1, source=source
    )
    table = take_table(section, "parameters", path, source=source)
    if not table:
        raise ConfigError(f"{path}.parameters", {}, "needs at least one parameter", source)
    parameters = {}
    for name, spread in table.items():
        where = f'{path}.parameters."{name}"'
        if name not in REGISTRY:
            raise ConfigError(
                where, spread, f"unknown parameter (known: {', '.join(REGISTRY)})", source
            )
        if not isinstance(spread, Mapping):
            raise ConfigError(where, spread, "must be a table with a distribution", source)
        distribution = parse_distribution(spread, where, extra_keys=("relative",), source=source)
        relative = take_bool(spread, "relative", where, default=False, source=source)
        parameters[name] = ParameterSpread(distribution, relative)
    requirements = _requirements(
        take_table(section, "requirements", path, default={}, source=source), source
    )
    if compute == "eigenvalues" and requirements.need_manoeuvre:
        raise ConfigError(
            f"{path}.requirements.{requirements.need_manoeuvre[0]}",
            getattr(requirements, requirements.need_manoeuvre[0]),
            'needs a manoeuvre: set campaign.compute = "manoeuvre"',
            source,
        )
    report_samples = take_int(
        section, "report_samples", path, default=None, minimum=1, source=source
    )
    defaults = CampaignSettings(
        samples, seed, compute, chunk_size, parameters, requirements, report_samples=report_samples
    )
    return dataclasses.replace(
        defaults,
        **{
            key: take_float(
                section, key, path, default=getattr(defaults, key), positive=True, source=source
            )
            for key in ("dt", "rtol", "atol")
        },
    )


def _requirements(table: Mapping[str, Any], source: str | None) -> Requirements:
    path = "campaign.requirements"
    names = tuple(Requirements.__dataclass_fields__)
    reject_unknown(table, names, path, source)
    values = {}
    for name in names:
        maximum = 1.0 if name.startswith("min_") else None
        values[name] = take_float(
            table, name, path, default=None, nonnegative=True, maximum=maximum, source=source
        )
    return Requirements(**values)


def _scaled(distribution: Distribution, factor: float) -> Distribution:
    if isinstance(distribution, Uniform):
        return Uniform(distribution.low * factor, distribution.high * factor)
    if isinstance(distribution, Normal):
        return Normal(distribution.mean * factor, distribution.std * factor)
    if isinstance(distribution, TruncatedNormal):
        d = distribution
        return TruncatedNormal(d.mean * factor, d.std * factor, d.low * factor, d.high * factor)
    raise InputError(f"relative spread: cannot scale a {type(distribution).__name__}")


def absolute_distributions(
    settings: CampaignSettings, params: SpacecraftParams
) -> dict[str, Distribution]:
    """Return each parameter's distribution in its own units (relative ones times the nominal).

    Parameters
    ----------
    settings : CampaignSettings
        The ``[campaign]`` section.
    params : SpacecraftParams
        The nominal model (the nominal values of relative spreads).

    Returns
    -------
    dict of str to Distribution

    Raises
    ------
    ConfigError
        When a relative spread's nominal value is not positive, or the model lacks the parameter.
    """
    result = {}
    for name, spread in settings.parameters.items():
        where = f'campaign.parameters."{name}"'
        try:
            nominal = parameter(name).get(params)
        except InputError as exc:
            raise ConfigError(where, None, str(exc)) from None
        if spread.relative:
            if not nominal > 0:
                raise ConfigError(
                    f"{where}.relative", True, f"the nominal value is {nominal:g}, not positive"
                )
            result[name] = _scaled(spread.distribution, nominal)
        else:
            result[name] = spread.distribution
    return result
