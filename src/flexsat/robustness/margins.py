"""The design's gain, phase, delay and disk margins (issue 14 item 5) on the spacecraft.

The loop is the linear model closed by the design's state feedback u = K x: the plant is the
spacecraft's ``linearize()`` (inputs the wheel torques Tx, Ty, Tz; outputs the state, C = I), the
controller the static gain K (positive feedback, flexsat's convention). The margins are
:func:`flexsat.robust.margins`'s:

- at the plant input, loop-at-a-time: each wheel-torque channel broken with the other two closed,
  its gain margins (upper and lower), phase margin and delay margin;
- disk margins (balanced) at the plant input and at the plant output (the state channels),
  loop-at-a-time and multiloop (independent factors in every channel at once, by mu).

The classical margins of a single state channel broken say little of a state-feedback loop, so
only the input's are kept. The model is the one the mu-analysis uses: with a ``[robustness]``
section, the parameters at its nominal values (a panel damping ratio set there replaces the
model's; an undamped panel mode that the torques move would leave the loop only marginally
stable, where margins are not defined).

Digital loop
------------
With ``implementation=`` (the ``[implementation]`` section) :func:`loop_margins` gives the same
margins for the sampled loop: the plant is the exact zero-order-hold discretisation with the
computational delay as a state (:func:`flexsat.sim.sampled.delayed_zoh`, state ``[x_k,
u_{k-1}]``, outputs the sampled states), a ``control.StateSpace`` with ``dt = sample_time``,
closed by the same static gain; the loop is broken at the wheel torques (or the states) of
that z-domain loop, and the frequency response is ``L(e^{j omega T})`` up to the Nyquist
frequency pi / T. Its delay margin is phase margin / crossover frequency, in seconds and in
samples: a continuous (fractional) added delay, beyond the configured one; an added delay of
whole samples (``z^-k``, exact) is tolerated up to ``delay_margin_whole_samples``.

The loop that flies
-------------------
With ``[sensors]`` (the observer-based controller), ``[design] feedback = "output"`` or
``integral = true``, :func:`analyse_all_margins` breaks the loop of the plant and that
controller (:func:`flexsat.design.loop.loop_controller`: continuous, or the flight software's
in z), at the wheel torques (input) and at what the controller measures (output); every
output says which loop (``"loop"``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.errors import InputError
from flexsat.robust import Margins, margins
from flexsat.robustness.options import RobustnessOptions
from flexsat.spacecraft import SpacecraftParams, build, perturb

if TYPE_CHECKING:
    import control
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.design import Design
    from flexsat.design.digital import ImplementationOptions
    from flexsat.design.loop import LoopController

__all__ = [
    "LoopMargins",
    "MarginsAnalysis",
    "analyse_all_margins",
    "analyse_margins",
    "digital_plant",
    "loop_margins",
]


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the spacecraft's state-feedback loop.

    Attributes
    ----------
    name : str
        Spacecraft name.
    nominal : mapping of str to float
        Parameters set for the analysis (the ``[robustness]`` nominal values), in their units.
    margins : Margins
        ``classical["input"]`` (one channel per wheel torque) and ``disk["input"]``,
        ``disk["output"]`` (loop-at-a-time and multiloop); ``worst()`` the smallest.
    note : str or None
        The model's note (effective terms).
    implementation : ImplementationOptions or None
        The sampled loop's sample time and delay; None for the continuous loop.
    controller : LoopController or None
        The controller the loop was closed with (:func:`flexsat.design.loop.loop_controller`);
        None: the static state feedback u = K x.
    """

    name: str
    nominal: Mapping[str, float]
    margins: Margins
    note: str | None
    implementation: ImplementationOptions | None = None
    controller: LoopController | None = None

    @property
    def digital(self) -> bool:
        """True for the sampled loop's margins."""
        return self.implementation is not None

    @property
    def loop(self) -> str:
        """The loop, in words."""
        ctrl = self.controller
        if ctrl is not None and (ctrl.feedback != "state" or ctrl.integral):
            where = "states" if ctrl.feedback == "state" else "measured outputs"
            if ctrl.digital:
                where = f"sampled {where}"
            return f"{ctrl.loop}, broken at the wheel torques (input) or the {where} (output)"
        if self.implementation is None:
            return (
                "state feedback u = K x, broken at the wheel torques (input) or the states (output)"
            )
        imp = self.implementation
        return (
            f"sampled state feedback u_k = K x_k (T = {imp.sample_time:g} s, torque "
            f"{imp.delay:g} s later, held: exact ZOH with the delay as a state), broken at the "
            "wheel torques (input) or the sampled states (output) of the z-domain loop"
        )

    @property
    def stable(self) -> bool:
        """Whether the margins exist at every location (the nominal loop is asymptotically
        stable, or only marginally so through poles no change there moves)."""
        return self.margins.stable

    @property
    def any_stable(self) -> bool:
        """Whether the margins exist at some location (e.g. at the wheel torques, where an
        undamped panel mode the gain leaves alone cannot be moved, but not at the states)."""
        parts = [*self.margins.classical.values(), *self.margins.disk.values()]
        return any(part.stable for part in parts)

    def as_dict(self) -> dict[str, Any]:
        """The margins for JSON (infinite ones null, with a reason)."""
        out: dict[str, Any] = {
            "spacecraft": self.name,
            "note": self.note,
            "loop": self.loop,
            "nominal": dict(self.nominal),
        }
        if self.controller is not None and self.controller.observer_eigenvalues is not None:
            out["observer_eigenvalues"] = self.controller.observer_eigenvalues
        if self.implementation is not None:
            out["sample_time"] = self.implementation.sample_time
            out["delay"] = self.implementation.delay
            out["delay_margin_meaning"] = (
                "delay_margin_s = phase margin / crossover frequency: a continuous (fractional) "
                "delay added to the configured one; delay_margin_samples = that / sample_time; "
                "delay_margin_whole_samples: the most whole samples of added delay (z^-k) that "
                "keep the loop stable"
            )
        return out | self.margins.as_dict()

    def plot(self, ax: Axes | None = None) -> Figure:
        """Nichols chart of each wheel-torque loop and the disk margins over frequency.

        Parameters
        ----------
        ax : array of matplotlib.axes.Axes, shape (2, 2), optional
            Where to draw (input row, output row); a new figure (no GUI) when omitted.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.plotting import axes_grid

        fig, axes = axes_grid(ax, (2, 2), (13.0, 9.6))
        if not self.any_stable:
            for a in axes.ravel():
                a.set_axis_off()
            axes[0, 0].text(0.0, 0.5, f"no margins: {self.margins.reason}", wrap=True)
            return fig
        self.margins.plot(axes)
        # the output row's left panel would hold the state channels' classical margins: the
        # smallest margins instead
        axes[1, 0].set_axis_off()
        worst = self.margins.worst()

        def shown(value: float, unit: str) -> str:
            return f"{value:.3g} {unit}" if np.isfinite(value) else "inf"

        lines = [
            "smallest margins",
            f"gain: {shown(worst.gain_margin_db, 'dB')} ({worst.gain_margin_at})",
            f"phase: {shown(worst.phase_margin_deg, 'deg')} ({worst.phase_margin_at})",
            f"delay: {shown(worst.delay_margin_s, 's')} ({worst.delay_margin_at})",
        ]
        if worst.disk_margin is not None:
            lines.append(f"disk: alpha {worst.disk_margin:.3g} ({worst.disk_margin_at})")
        axes[1, 0].text(0.05, 0.95, "\n".join(lines), va="top", family="monospace")
        if self.name:
            feedback = "state" if self.controller is None else self.controller.feedback
            kind = {"state": "state-feedback", "output": "output-feedback"}.get(
                feedback, "observer-based"
            )
            kind = (
                f"{kind} loop"
                if self.implementation is None
                else f"sampled {kind} loop (T = {self.implementation.sample_time:g} s, delay "
                f"{self.implementation.delay:g} s)"
            )
            fig.suptitle(f"{self.name}: margins of the {kind}")
        return fig


def digital_plant(
    plant: control.StateSpace, implementation: ImplementationOptions
) -> control.StateSpace:
    """The sampled plant: exact zero-order hold with the computational delay as a state.

    Parameters
    ----------
    plant : control.StateSpace
        Continuous ``x' = A x + B u``, ``y = x`` (the spacecraft's ``linearize()``).
    implementation : ImplementationOptions
        Sample time T and delay (``0 <= delay <= T``), s.

    Returns
    -------
    control.StateSpace
        ``dt = T``; state ``[x_k, u_{k-1}]`` (``x_k`` alone without delay), input ``u_k``
        (the same names), output ``x_k`` (the same names):
        ``x_{k+1} = Phi x_k + Gamma0 u_k + Gamma1 u_{k-1}``.

    Examples
    --------
    A double integrator at 1 s with half a sample of delay, ``y = x``: one more state.

    >>> import control
    >>> from flexsat.design.digital import ImplementationOptions
    >>> p = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), 0)
    >>> d = digital_plant(p, ImplementationOptions(1.0, delay=0.5))
    >>> d.nstates, d.dt, d.B[:, 0].tolist()
    (3, 1.0, [0.125, 0.5, 1.0])
    """
    import control

    from flexsat.sim.sampled import delayed_zoh

    a, b = np.asarray(plant.A, dtype=float), np.asarray(plant.B, dtype=float)
    c = np.asarray(plant.C, dtype=float)
    if np.any(np.asarray(plant.D) != 0) or plant.dt not in (0, None):
        raise ValueError("digital_plant: needs a continuous, strictly proper plant")
    zoh = delayed_zoh(a, b, implementation.sample_time, implementation.delay)
    phi_a, gamma_a = zoh.matrices()
    c_a = np.zeros((c.shape[0], phi_a.shape[0]))
    c_a[:, : a.shape[0]] = c
    return control.ss(
        phi_a,
        gamma_a,
        c_a,
        np.zeros((c.shape[0], b.shape[1])),
        implementation.sample_time,
        inputs=plant.input_labels,
        outputs=plant.output_labels,
    )


def loop_margins(
    params: SpacecraftParams,
    gain: np.ndarray | Design | LoopController,
    options: RobustnessOptions | None = None,
    *,
    name: str = "",
    note: str | None = None,
    implementation: ImplementationOptions | None = None,
    locations: Sequence[str] = ("input", "output"),
) -> LoopMargins:
    """Loop-at-a-time classical margins at the wheel torques and disk margins at the input and
    the output of the spacecraft closed by its controller: u = K x (or, with
    ``implementation``, the sampled loop u_k = K x_k), or any controller that flies.

    Parameters
    ----------
    params : SpacecraftParams
        The model.
    gain : ndarray, shape (3, 2 nq), Design or LoopController
        State feedback u = K x, N m per state unit (a design's ``gain``); a Design (its
        output feedback on the measurements, its integral action as a dynamic controller); or
        the controller itself (:func:`flexsat.design.loop.loop_controller`, e.g. observer-based,
        continuous or digital), broken at the plant input and at what it measures.
    options : RobustnessOptions, optional
        The ``[robustness]`` section: its parameters' nominal values are set on the model first.
    name, note : str, optional
        For the result.
    implementation : ImplementationOptions, optional
        The ``[implementation]`` section: the margins of the digital loop, the plant sampled
        every ``sample_time`` (zero-order hold) with the torque ``delay`` late
        (:func:`digital_plant`), broken in z; frequencies up to pi / sample_time. The delay
        margin is then phase margin / crossover frequency (s, and in samples), a continuous
        added delay; ``delay_margin_whole_samples`` counts whole samples.
    locations : sequence of {"input", "output"}, optional
        Where the disk margins are computed (default both); ``("input",)`` skips the multiloop
        margin broken at every state, most of the cost (e.g. :func:`flexsat.tune.tune`'s
        finalists when only the input's margin is required).

    Returns
    -------
    LoopMargins
        ``stable`` False (no margins, the reason in ``margins.reason``) when the nominal loop is
        not asymptotically stable (for the digital loop: an eigenvalue outside the unit circle).

    Raises
    ------
    InputError
        A digital ``LoopController`` whose timing differs from ``implementation``, or a
        continuous one with ``implementation``.

    Examples
    --------
    >>> from flexsat import study
    >>> from flexsat.design import design
    >>> from flexsat.robustness import loop_margins
    >>> paper = study.load(study.bundled_example("paper.toml"))
    >>> gain = design(paper.spacecraft, paper.design).gain
    >>> result = loop_margins(paper.config.params, gain, paper.robustness)
    >>> [ch.name for ch in result.margins.classical["input"].channels]
    ['Tx', 'Ty', 'Tz']
    >>> bool(result.margins.disk["input"].multiloop.alpha > 1)
    True

    The sampled loop of eosat at 10 Hz with 20 ms of delay:

    >>> from flexsat.design.digital import ImplementationOptions
    >>> eosat = study.load(study.bundled_example("eosat.toml"))
    >>> gain = design(eosat.spacecraft, eosat.design).gain
    >>> sampled = loop_margins(eosat.config.params, gain, eosat.robustness,
    ...                        implementation=ImplementationOptions(0.1, delay=0.02))
    >>> sampled.margins.dt, sampled.stable
    (0.1, True)
    """
    from flexsat.design.loop import LoopController, loop_controller

    nominal: dict[str, float] = {}
    if options is not None:
        nominal = {p.name: p.nominal for p in options.parameters}
        params = perturb(params, nominal)
    model = build(params)
    if isinstance(gain, LoopController):
        controller = gain
        implementation = _timing(controller, implementation)
    else:
        controller = loop_controller(model, gain, implementation=implementation)
    a, b = model.state_matrices()
    plant = controller.plant(a, b, model.linearize().input_labels)
    if implementation is not None:
        plant = digital_plant(plant, implementation)
    law = controller.system() if controller.dynamic else controller.d
    found = margins(plant, law, feedback="positive", locations=("input", *locations))
    kept = {loc: c for loc, c in found.classical.items() if loc == "input"}
    return LoopMargins(
        name=name,
        nominal=nominal,
        margins=dataclasses.replace(found, classical=kept),
        note=note,
        implementation=implementation,
        controller=controller,
    )


def _timing(
    controller: LoopController, implementation: ImplementationOptions | None
) -> ImplementationOptions | None:
    """The sampled loop's timing: the digital controller's, which ``implementation`` (when
    given) must agree with; None for a continuous controller, which ``implementation`` must
    not sample."""
    from flexsat.design.digital import ImplementationOptions

    if controller.sample_time is None:
        if implementation is not None:
            raise InputError(
                "loop_margins: a continuous controller with implementation= (make the digital "
                "controller with loop_controller(..., implementation=))"
            )
        return None
    if implementation is None:
        return ImplementationOptions(controller.sample_time, controller.delay)
    if (implementation.sample_time, implementation.delay) != (
        controller.sample_time,
        controller.delay,
    ):
        raise InputError(
            f"loop_margins: implementation (T = {implementation.sample_time:g} s, delay "
            f"{implementation.delay:g} s) differs from the digital controller's (T = "
            f"{controller.sample_time:g} s, delay {controller.delay:g} s)"
        )
    return implementation


@dataclass(frozen=True)
class MarginsAnalysis:
    """The margins ``flexsat margins`` prints: the continuous loop's, and the sampled loop's.

    Attributes
    ----------
    continuous : LoopMargins
        The loop u = K x.
    digital : LoopMargins or None
        The sampled loop of ``[implementation]``; None when the config has none.
    """

    continuous: LoopMargins
    digital: LoopMargins | None = None

    def as_dict(self) -> dict[str, Any]:
        """The continuous margins' document, with key ``"digital"`` when there is a sampled
        loop."""
        out = self.continuous.as_dict()
        if self.digital is not None:
            out["digital"] = self.digital.as_dict()
        return out


def analyse_margins(path: str | Path) -> LoopMargins:
    """Read a config, design its controller, and compute the loop's margins.

    Parameters
    ----------
    path : str or Path
        Config with a ``[design]`` section (and optionally ``[robustness]``, whose nominal
        parameter values are used).

    Returns
    -------
    LoopMargins
        The continuous loop's (:func:`analyse_all_margins` adds the sampled loop's).
    """
    return analyse_all_margins(path, digital=False).continuous


def analyse_all_margins(path: str | Path, *, digital: bool = True) -> MarginsAnalysis:
    """Read a config, design its controller, and compute the continuous and digital margins.

    Parameters
    ----------
    path : str or Path
        Config with a ``[design]`` section (optionally ``[robustness]``, whose nominal
        parameter values are used, and ``[implementation]``, which adds the sampled loop).
    digital : bool
        Compute the sampled loop's margins when the config has ``[implementation]``.

    Returns
    -------
    MarginsAnalysis

    Raises
    ------
    flexsat.ConfigError
        ``[sensors]`` from which no Kalman filter exists on this model.
    """
    from flexsat.design import design
    from flexsat.design.loop import study_controller
    from flexsat.study import load

    loaded = load(path).require("design")
    sc = loaded.spacecraft
    found = design(sc, loaded.design)
    continuous = loop_margins(
        loaded.config.params,
        study_controller(loaded, found),
        loaded.robustness,
        name=sc.name,
        note=sc.note,
    )
    sampled = None
    if digital and loaded.implementation is not None:
        sampled = loop_margins(
            loaded.config.params,
            study_controller(loaded, found, digital=True),
            loaded.robustness,
            name=sc.name,
            note=sc.note,
        )
    return MarginsAnalysis(continuous, sampled)
