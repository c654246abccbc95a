"""Implementation: the controller as flown (``[implementation]``, ``[sensors]``).

The sample rate and delay, the sampled loop's stability with its slowest and least damped
eigenvalues in z (and their continuous equivalents ``ln z / T``), the observer, the sampled
loop's margins beside the continuous ones, and the ``[simulation]`` manoeuvre flown by the
digital controller with the wheels' limits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.design.digital import ARCSEC
from flexsat.names import AXES
from flexsat.report.document import Column, Figure, Section, Table, figure_png
from flexsat.report.results import NotComputed
from flexsat.sim.figure import manoeuvre_plot

if TYPE_CHECKING:
    from flexsat.report.results import ImplementationResults, SimulationResults
    from flexsat.robustness import LoopMargins

__all__ = ["EIGENVALUES_SHOWN", "implementation_section", "notable_eigenvalues"]

EIGENVALUES_SHOWN = 4
"""Eigenvalues listed of each kind: the slowest (largest |z|) and the least damped."""


def notable_eigenvalues(
    z: np.ndarray, sample_time: float, count: int = EIGENVALUES_SHOWN
) -> list[tuple[str, complex, complex]]:
    """The slowest and the least damped eigenvalues of a discrete loop, one per conjugate pair.

    Parameters
    ----------
    z : ndarray of complex
        Eigenvalues in z.
    sample_time : float
        T, s.
    count : int
        How many of each kind.

    Returns
    -------
    list of (str, complex, complex)
        ``(kind, z, s)`` with ``s = ln(z) / T`` (rad/s), kind ``"slowest"`` (largest |z|) or
        ``"least damped"`` (smallest damping ratio ``-Re s / |s|``); an eigenvalue of both
        kinds is listed once, as the slowest, and a repeated eigenvalue once. ``z = 0`` (a
        delay state) is left out.

    Examples
    --------
    >>> rows = notable_eigenvalues(np.array([0.5, 0.9, 0.0, 0.95j, -0.95j]), 0.1, count=1)
    >>> [(kind, round(abs(z), 2)) for kind, z, _ in rows]
    [('slowest', 0.95), ('least damped', 0.9)]
    """
    z = np.asarray(z, dtype=complex).ravel()
    upper = z[(z.imag >= 0) & (z != 0)]
    s = np.log(upper) / sample_time
    damping = np.where(np.abs(s) > 0, -s.real / np.maximum(np.abs(s), 1e-300), 1.0)
    # repeated eigenvalues (the separation principle repeats the plant's) are listed once
    distinct: list[int] = []
    for i in np.argsort(-np.abs(upper), kind="stable"):
        if all(abs(upper[i] - upper[j]) > 1e-9 * max(abs(upper[i]), 1.0) for j in distinct):
            distinct.append(int(i))
    slowest = distinct[:count]
    rest = [i for i in distinct if i not in slowest]
    least = sorted(rest, key=lambda i: (damping[i], -abs(upper[i])))[:count]
    return [("slowest", complex(upper[i]), complex(s[i])) for i in slowest] + [
        ("least damped", complex(upper[i]), complex(s[i])) for i in least
    ]


def _eigen_rows(z: np.ndarray, sample_time: float, what: str) -> list[tuple[Any, ...]]:
    rows = []
    for kind, value, s in notable_eigenvalues(z, sample_time):
        frequency = abs(s)
        rows.append(
            (
                what,
                kind,
                value,
                abs(value),
                s,
                -s.real / frequency if frequency > 0 else None,
                frequency,
            )
        )
    return rows


_EIGEN_COLUMNS = (
    Column("loop", "text"),
    Column("kind", "text"),
    Column("z", "eigenvalue"),
    Column("|z|"),
    Column("s = ln z / T (rad/s)", "eigenvalue"),
    Column("damping ratio"),
    Column("|s| (rad/s)"),
)


def _margin_rows(continuous: LoopMargins, digital: LoopMargins) -> list[tuple[Any, ...]]:
    rows: list[tuple[Any, ...]] = []
    cont, dig = continuous.margins, digital.margins
    if cont.classical["input"].stable and dig.classical["input"].stable:
        pairs = zip(cont.classical["input"].channels, dig.classical["input"].channels, strict=True)
        for c, d in pairs:
            rows += [
                (d.name, "phase margin (deg)", c.phase_margin_deg, d.phase_margin_deg),
                (d.name, "delay margin (s)", c.delay_margin_s, d.delay_margin_s),
                (d.name, "delay margin (whole samples)", None, d.delay_margin_whole_samples),
                (d.name, "gain margin, upper (dB)", c.gain_margin_upper_db, d.gain_margin_upper_db),
                (d.name, "gain margin, lower (dB)", c.gain_margin_lower_db, d.gain_margin_lower_db),
            ]
    ctrl = digital.controller
    outputs = "states" if ctrl is None or ctrl.feedback == "state" else "measured outputs"
    for location, label in (("input", "wheel torques"), ("output", outputs)):
        c, d = cont.disk[location], dig.disk[location]
        if not (c.stable and d.stable):
            continue
        rows.append(
            (
                label,
                "disk margin alpha, loop-at-a-time (worst)",
                min(ch.alpha for ch in c.channels),
                min(ch.alpha for ch in d.channels),
            )
        )
        rows.append((label, "disk margin alpha, multiloop", c.multiloop.alpha, d.multiloop.alpha))
    return rows


def implementation_section(
    results: ImplementationResults,
    continuous: LoopMargins,
    simulation: SimulationResults,
) -> Section:
    """The digital controller: rate, delay, loop in z, observer, margins and a manoeuvre.

    Parameters
    ----------
    results : ImplementationResults
        From the study (``[implementation]`` and/or ``[sensors]``).
    continuous : LoopMargins
        The continuous loop's margins, shown beside the sampled loop's.
    simulation : SimulationResults
        The continuous manoeuvres, for the same manoeuvre's metrics beside the digital one.

    Returns
    -------
    Section
    """
    imp, sensors = results.implementation, results.sensors
    explanation = [
        "The controller as the flight computer flies it: the state is sampled every T, the "
        "command u_k = u_ff + K (x_k - x_ref) (the continuous EA gain, emulated) reaches the "
        "wheels after the computational delay and is held until the next one arrives. The "
        "sampled loop is the exact zero-order-hold discretisation with the delay as a state "
        "(x_k and u_{k-1}): its eigenvalues are in z, stable inside the unit circle; "
        "s = ln z / T is the continuous eigenvalue each stands for."
    ]
    items: list[Table | Figure] = []
    rows: list[tuple[Any, ...]] = []
    if imp is not None:
        rows += [
            ("sample time T", imp.sample_time, "s"),
            ("sample rate 1 / T", 1.0 / imp.sample_time, "Hz"),
            ("computational delay", imp.delay, "s"),
            ("delay / T", imp.delay / imp.sample_time, ""),
            ("torque quantum", imp.torque_quantum, "N m"),
            (
                "attitude noise on the measured state, state feedback (1 sigma)",
                imp.attitude_noise / ARCSEC,
                "arcsec",
            ),
            ("rate noise on the measured state, state feedback (1 sigma)", imp.rate_noise, "rad/s"),
        ]
    else:
        explanation.append(
            "The config has [sensors] but no [implementation]: without a sample time there is "
            "no sampled loop, no observer and no digital manoeuvre to show."
        )
    if sensors is not None:
        rows += [
            ("star tracker noise (1 sigma)", sensors.star_tracker_noise / ARCSEC, "arcsec"),
            ("star tracker rate", sensors.star_tracker_rate, "Hz"),
            ("gyro angle random walk", sensors.angle_random_walk, "rad/sqrt(s)"),
            ("gyro bias instability (1 sigma)", sensors.bias_instability, "rad/s"),
            ("process noise the filter assumes (1 sigma)", sensors.process_noise, "N m"),
        ]
    items.append(
        Table(
            key="implementation-settings",
            caption="How the controller is flown ([implementation], [sensors])",
            columns=(Column("quantity", "text"), Column("value"), Column("unit", "text")),
            rows=tuple(rows),
        )
    )
    if imp is None:
        return Section("implementation", "Implementation", tuple(explanation), tuple(items))
    loop = results.loop
    period = imp.sample_time
    explanation.append(
        f"Sampled state-feedback loop: {'stable' if loop.stable else 'UNSTABLE'}, spectral "
        f"radius max |z| = {loop.spectral_radius:.6f}."
    )
    eigen_rows = _eigen_rows(loop.eigenvalues, period, "state feedback")
    observer = results.observer
    if isinstance(observer, NotComputed):
        explanation.append(f"No observer: {observer.message}")
    elif observer is not None:
        explanation.append(
            "Observer: a steady-state Kalman filter in predictor form on the sampled plant "
            "with its delay, from the star tracker's angles and the gyros' rates (their noise "
            f"above); the loop of plant, filter and gain is "
            f"{'stable' if observer.stable else 'UNSTABLE'} (max |z| = "
            f"{observer.spectral_radius:.6f}), the filter alone has max |z| = "
            f"{float(np.max(np.abs(observer.observer_eigenvalues))):.6f}."
        )
        eigen_rows += _eigen_rows(observer.observer_eigenvalues, period, "observer (Phi - L C)")
        eigen_rows += _eigen_rows(observer.eigenvalues, period, "plant + observer + gain")
    items.append(
        Table(
            key="implementation-eigenvalues",
            caption="Slowest and least damped eigenvalues of the sampled loops, in z and as "
            "s = ln z / T",
            columns=_EIGEN_COLUMNS,
            rows=tuple(eigen_rows),
            note="One eigenvalue of each conjugate pair, a repeated one once; z = 0 (the delay "
            "states) left out. Slowest: the largest |z|; least damped: the smallest damping "
            "ratio of ln z / T.",
        )
    )
    if loop.modes:
        items.append(
            Table(
                key="implementation-attitude-modes",
                caption="Attitude modes of the sampled loop beside e^{lambda T} of the "
                "continuous design's request",
                columns=(
                    Column("axis", "text"),
                    Column("requested z", "eigenvalue"),
                    Column("obtained z", "eigenvalue"),
                    Column("relative error"),
                    Column("obtained s = ln z / T (rad/s)", "eigenvalue"),
                ),
                rows=tuple(
                    (m.axis, m.requested, m.obtained, m.relative_error, m.continuous)
                    for m in loop.modes
                ),
            )
        )
    margins = results.margins
    if margins is not None:
        explanation.append(
            "Margins of the sampled loop, broken at each wheel torque of the z-domain loop "
            "(the others closed) and at the plant input and output for the disk margins, "
            "beside the continuous loop's (section Margins). The delay margin is phase margin "
            "/ crossover frequency, an added continuous delay on top of the configured one; "
            "in whole samples, the most z^-1 factors the loop tolerates. "
            f"Sampled loop: {margins.loop}. Continuous loop: {continuous.loop}."
        )
        if not margins.any_stable:
            explanation.append(f"The sampled loop has no margins: {margins.margins.reason}.")
        else:
            items.append(
                Table(
                    key="implementation-margins",
                    caption="Margins of the sampled loop beside the continuous loop's",
                    columns=(
                        Column("channel", "text"),
                        Column("margin", "text"),
                        Column("continuous"),
                        Column(f"digital (T = {period:g} s, delay {imp.delay:g} s)"),
                    ),
                    rows=tuple(_margin_rows(continuous, margins)),
                    note="inf: no gain change in that direction destabilises the loop; the "
                    "sampled loop has a phase crossing at the Nyquist frequency pi / T, where "
                    "the continuous one has none.",
                )
            )
    manoeuvre = results.manoeuvre
    options = simulation.options
    kind = "step" if options.profile == "step" else "slew"
    if isinstance(manoeuvre, NotComputed):
        explanation.append(f"The digital manoeuvre could not be flown: {manoeuvre.message}")
    elif manoeuvre is not None and results.metrics is not None:
        m = results.metrics
        axis = options.axis
        i = AXES.index(axis)
        limits = "with" if manoeuvre.saturation else "without"
        explanation.append(
            f"The [simulation] manoeuvre, a {options.step:g} rad {kind} in {axis}, flown for "
            f"{options.t_final:g} s by {results.flown_by} on the "
            f"{'nonlinear' if options.nonlinear else 'linear'} model, {limits} the wheels' "
            "torque and momentum limits, beside the continuous controller's run of the same "
            "manoeuvre (section manoeuvres)."
        )
        continuous_metrics = simulation.ea.metrics.get(axis, {}).get(
            "nonlinear" if options.nonlinear else "linear"
        )
        c = None if isinstance(continuous_metrics, NotComputed) else continuous_metrics

        def value(metrics: Any, name: str, index: int | None = i) -> Any:
            if metrics is None:
                return None
            v = np.asarray(getattr(metrics, name), dtype=float)
            return float(v[index]) if index is not None else float(np.max(v))

        rows = [
            ("settling time 2 % (s)", value(c, "settling_time"), value(m, "settling_time")),
            ("overshoot (%)", value(c, "overshoot"), value(m, "overshoot")),
            ("final error (rad)", value(c, "final_error"), value(m, "final_error")),
            ("peak panel deflection (mm)", _mm(c), _mm(m)),
        ]
        wheels = m.wheels or tuple(f"T{a}" for a in "xyz")
        for j, name in enumerate(wheels):
            rows.append(
                (
                    f"peak torque, {name} (N m)",
                    value(c, "peak_torque", j),
                    value(m, "peak_torque", j),
                )
            )
        for j, name in enumerate(wheels):
            rows.append(
                (
                    f"peak momentum, {name} (N m s)",
                    value(c, "peak_momentum", j),
                    value(m, "peak_momentum", j),
                )
            )
        items.append(
            Figure(
                "implementation-manoeuvre-figure",
                f"The {kind} flown by the digital controller: attitude angles with the "
                "reference (top) and each wheel's torque command, held over the sample, with "
                "its limits (bottom).",
                figure_png(manoeuvre_plot(manoeuvre)),
            )
        )
        items.append(
            Table(
                key="implementation-manoeuvre",
                caption=f"The {kind} in {axis}: continuous controller beside the digital one",
                columns=(
                    Column("quantity", "text"),
                    Column("continuous"),
                    Column("digital"),
                ),
                rows=tuple(rows),
                note="Peak torques are of the commands, limited to each wheel's max_torque "
                "when saturation is on; the digital commands are also rounded to the torque "
                "quantum.",
            )
        )
    return Section("implementation", "Implementation", tuple(explanation), tuple(items))


def _mm(metrics: Any) -> float | None:
    return None if metrics is None else 1e3 * float(metrics.peak_deflection)
