"""The campaign's evaluator: closed-loop metrics of a batch of sampled spacecraft.

Each sample is the nominal spacecraft with some physical parameters drawn from their
distributions, closed by the nominal design's controller, fixed over the campaign (the
controller that flies is designed once, on the nominal model). Per sample, vectorised over a
chunk:

* ``"eigenvalues"``: the closed-loop eigenvalues of ``A + B K`` (C = I), or, with a dynamic
  controller (``[sensors]``: the observer-based controller, its filter designed on the nominal
  model; integral action), of the whole loop of plant and controller
  (:meth:`flexsat.design.loop.LoopController.closed_loop`, continuous), from the model's batch
  builders and one batched ``numpy.linalg.eigvals`` on the stacked matrices: stable?, largest
  real part, worst damping ratio and the frequency of that mode;
* ``"manoeuvre"``: the above, plus the step manoeuvre of ``[simulation]`` by the batched nonlinear
  simulation (:func:`flexsat.sim.simulate_batch`) and its metrics (under the state-feedback
  gain: the batched simulation has no observer);

and whether the requirements of ``[campaign.requirements]`` hold (``requirements_met``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexsat.campaign.settings import Requirements
from flexsat.names import AXES
from flexsat.stability import not_unstable

__all__ = ["SpacecraftContext", "band_split", "closed_loop_metrics", "evaluate"]


@dataclass(frozen=True)
class SpacecraftContext:
    """What every sample shares: the nominal model, the fixed gain, the manoeuvre, requirements.

    Attributes
    ----------
    params : flexsat.spacecraft.SpacecraftParams
        The nominal parameters; samples replace some of them.
    gain : ndarray, shape (3, 2 nq)
        The nominal design's gain K (u = K x), N m per state unit.
    compute : str
        ``"eigenvalues"`` or ``"manoeuvre"``.
    requirements : Requirements
    band_split : float
        Frequency between the attitude and the panel modes (rad/s), see :func:`band_split`.
    manoeuvre : mapping
        Keyword arguments of :func:`flexsat.sim.simulate_batch` besides the arrays and gains
        (``references``, ``t_final``, ...); empty for ``"eigenvalues"``.
    controller : LoopController or None
        The continuous controller that flies when it is not the static state gain (observer,
        integrators, output feedback): the eigenvalues are of its whole loop.
    """

    params: Any
    gain: np.ndarray
    compute: str
    requirements: Requirements
    band_split: float = math.inf
    manoeuvre: Mapping[str, Any] = field(default_factory=dict)
    controller: Any = None

    @property
    def loop(self) -> str:
        """The loop whose eigenvalues are computed, in words (the ``"loop"`` of the outputs)."""
        if self.controller is None:
            from flexsat.design.loop import STATE_FEEDBACK

            return STATE_FEEDBACK
        words = self.controller.loop
        if self.compute == "manoeuvre":
            words += "; manoeuvres under the state-feedback gain u = K x (no observer)"
        return words


def band_split(a: np.ndarray, b: np.ndarray, gain: np.ndarray, n_attitude: int = 3) -> float:
    """Frequency separating the attitude modes from the panel modes of a closed loop (rad/s).

    Each mode of ``A + B K`` is an attitude mode when most of its eigenvector's coordinate part
    (the first half of the state) lies on the attitude angles; the split is the geometric mean of
    the fastest attitude mode and the slowest panel mode. Computed once on the nominal model, it
    then sorts every sample's modes by frequency alone, which is cheap and robust to the modest
    frequency shifts of a parameter spread.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Open-loop state matrix of ``x = [q, q']``.
    b : ndarray, shape (n, 3)
        Input matrix.
    gain : ndarray, shape (3, n)
        Gain K (u = K x).
    n_attitude : int, optional
        Attitude coordinates at the start of q.

    Returns
    -------
    float
        rad/s; ``inf`` when there are no panel modes.
    """
    eigenvalues, vectors = np.linalg.eig(a + b @ gain)
    nq = a.shape[0] // 2
    q = np.abs(vectors[:nq]) ** 2
    attitude = q[:n_attitude].sum(axis=0) > 0.5 * q.sum(axis=0)
    magnitude = np.abs(eigenvalues)
    if attitude.all():
        return math.inf
    if not attitude.any():
        return 0.0
    return float(np.sqrt(magnitude[attitude].max() * magnitude[~attitude].min()))


def closed_loop_metrics(
    a: np.ndarray,
    b: np.ndarray,
    gain: np.ndarray,
    split: float = math.inf,
    controller: Any = None,
) -> dict[str, np.ndarray]:
    """Stability and damping of stacked closed loops ``A + B K`` (C = I), or of the whole loops
    of a dynamic controller.

    Parameters
    ----------
    a : ndarray, shape (n, 2 nq, 2 nq)
        Open-loop state matrices (1/s, 1/s^2).
    b : ndarray, shape (n, 2 nq, 3)
        Input matrices.
    gain : ndarray, shape (3, 2 nq) or (n, 3, 2 nq)
        State-feedback gain(s).
    split : float, optional
        Modes slower than this are attitude modes, the others panel modes (rad/s), see
        :func:`band_split`.
    controller : LoopController, optional
        A continuous controller (:func:`flexsat.design.loop.loop_controller`): the
        eigenvalues are then those of plant and controller together (its filter's among
        them), ``gain`` unused.

    Returns
    -------
    dict of str to ndarray, each shape (n,)
        ``stable`` (no eigenvalue in the right half-plane, :func:`flexsat.stability.not_unstable`:
        undamped modes count as marginally stable), ``max_real_part`` (1/s), ``worst_damping``
        (smallest damping ratio -Re/|lambda| over every mode), ``worst_damping_frequency``
        (|lambda| of that mode, rad/s), ``attitude_damping`` and ``panel_damping`` (smallest
        damping ratio of the modes below and above ``split``; NaN when there are none).
    """
    if controller is None:
        eigenvalues = np.linalg.eigvals(a + b @ gain)
    else:
        eigenvalues = np.linalg.eigvals(controller.closed_loop(a, b))
    magnitude = np.abs(eigenvalues)
    # A zero eigenvalue has no damping ratio; call it 0 (it is not asymptotically stable).
    damping = -eigenvalues.real / np.where(magnitude > 0, magnitude, 1.0)
    worst = np.argmin(damping, axis=1)
    rows = np.arange(eigenvalues.shape[0])
    slow = magnitude < split
    with np.errstate(invalid="ignore"):
        attitude = np.where(slow, damping, np.inf).min(axis=1)
        panel = np.where(slow, np.inf, damping).min(axis=1)
    return {
        "stable": not_unstable(eigenvalues, axis=1),
        "max_real_part": eigenvalues.real.max(axis=1),
        "worst_damping": damping[rows, worst],
        "worst_damping_frequency": magnitude[rows, worst],
        "attitude_damping": np.where(np.isinf(attitude), np.nan, attitude),
        "panel_damping": np.where(np.isinf(panel), np.nan, panel),
    }


def _met(values: np.ndarray, limit: float | None, *, upper: bool) -> np.ndarray:
    if limit is None:
        return np.ones(values.shape, dtype=bool)
    # NaN (a metric that could not be computed) fails every requirement.
    return values <= limit if upper else values >= limit


def evaluate(
    parameters: dict[str, np.ndarray], context: SpacecraftContext
) -> dict[str, np.ndarray]:
    """Metrics of a batch of sampled spacecraft under the nominal gain (the campaign evaluator).

    Parameters
    ----------
    parameters : dict of str to ndarray, each shape (n,)
        Sampled parameter values, names of :data:`flexsat.spacecraft.PARAMETERS`.
    context : SpacecraftContext

    Returns
    -------
    dict of str to ndarray, each shape (n,)
        :func:`closed_loop_metrics`, the manoeuvre metrics for ``"manoeuvre"``, and
        ``requirements_met``.
    """
    from flexsat import spacecraft

    matrices = spacecraft.matrices(context.params, parameters)
    a, b = spacecraft.state_space(matrices)
    metrics = closed_loop_metrics(
        a, b, context.gain, context.band_split, controller=context.controller
    )
    req = context.requirements
    met = metrics["stable"].copy()
    met &= _met(metrics["attitude_damping"], req.min_attitude_damping, upper=False)
    met &= _met(metrics["panel_damping"], req.min_panel_damping, upper=False)
    if context.compute == "manoeuvre":
        manoeuvre = _manoeuvre_metrics(parameters, context)
        metrics.update(manoeuvre)
        met &= _met(manoeuvre["settling_time"], req.max_settling_time, upper=True)
        met &= _met(manoeuvre["overshoot"], req.max_overshoot, upper=True)
        met &= _met(manoeuvre["peak_deflection"], req.max_deflection, upper=True)
        met &= _met(manoeuvre["coupling"], req.max_coupling, upper=True)
    metrics["requirements_met"] = met
    return metrics


def _manoeuvre_metrics(
    parameters: dict[str, np.ndarray], context: SpacecraftContext
) -> dict[str, np.ndarray]:
    from flexsat import sim, spacecraft

    settings = dict(context.manoeuvre)
    axis = settings.pop("axis")
    reference = np.asarray(settings.pop("reference"), dtype=float)
    count = next(iter(parameters.values())).shape[0]
    result = sim.simulate_batch(
        spacecraft.batch_arrays(context.params, parameters),
        np.broadcast_to(context.gain, (count, *context.gain.shape)),
        np.broadcast_to(reference, (count, 3)),
        nominal=spacecraft.build(context.params),
        **settings,
    )
    m = result.metrics
    stepped = AXES.index(axis)
    others = [i for i in range(3) if i != stepped]
    with np.errstate(invalid="ignore"):
        coupling = np.nanmax(np.asarray(m.coupling)[:, others], axis=1)
    return {
        "simulation_status": np.asarray(result.status, dtype=np.int64),
        "settled": np.asarray(m.settled)[:, stepped],
        "settling_time": np.asarray(m.settling_time)[:, stepped],
        "overshoot": np.asarray(m.overshoot)[:, stepped],
        "coupling": coupling,
        "peak_deflection": np.asarray(m.peak_deflection, dtype=float),
        "rms_deflection": np.asarray(m.rms_deflection, dtype=float),
        "peak_twist": np.asarray(m.peak_twist, dtype=float),
        "peak_torque": np.asarray(m.peak_torque).max(axis=1),
        "peak_momentum": np.asarray(m.peak_momentum).max(axis=1),
    }
