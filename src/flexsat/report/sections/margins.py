"""Margins: loop-at-a-time gain, phase and delay margins at the wheel torques, and disk margins
at the plant input and output, with their figure."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexsat.report.document import Column, Figure, Section, Table, figure_png

if TYPE_CHECKING:
    from flexsat.robustness import LoopMargins

__all__ = ["margins_section"]


def margins_section(margins: LoopMargins, digital: LoopMargins | None = None) -> Section:
    """The EA design's margins: a table per kind and the Nichols / disk-margin figure.

    Parameters
    ----------
    margins : LoopMargins
        From :func:`flexsat.robustness.loop_margins`.
    digital : LoopMargins, optional
        The sampled loop's (``loop_margins(..., implementation=)``): its tables and figure
        follow the continuous loop's.

    Returns
    -------
    Section
    """
    section = _section(margins)
    if digital is None:
        return section
    imp = digital.implementation
    more = _section(
        digital,
        key="margins-digital",
        what=f"sampled loop, T = {imp.sample_time:g} s, delay {imp.delay:g} s",
    )
    return Section(
        key=section.key,
        title=section.title,
        explanation=(
            *section.explanation,
            f"The same margins of the sampled loop (T = {imp.sample_time:g} s, the torque "
            f"{imp.delay:g} s late, exact zero-order hold with the delay as a state) follow, "
            "broken in z; frequencies go up to the Nyquist frequency pi / T. Its delay margin "
            "is phase margin / crossover frequency, a continuous delay added to the "
            "configured one (in whole samples: the most z^-1 factors tolerated).",
            *more.explanation[1:],
        ),
        items=(*section.items, *more.items),
    )


def _section(margins: LoopMargins, key: str = "margins", what: str = "EA design") -> Section:
    """The section of one loop's margins; tables and figure keyed ``<key>-...``."""
    explanation = (
        "The margins a design review signs off, for the linear model closed by the EA gain "
        "u = K x (with the [robustness] section's nominal parameter values). Loop-at-a-time: "
        "one wheel-torque channel is broken with the other two closed; its gain margins are "
        "the gain changes (dB) that destabilise, its phase margin the phase change, its delay "
        "margin the added delay. Disk margins (balanced) bound simultaneous gain and phase "
        "changes: alpha is the size of the disk of factors tolerated, loop-at-a-time in one "
        "channel or multiloop in every channel at once (by mu), at the plant input (the "
        "torques) and at its output (the states).",
        f"Loop analysed: {margins.loop}.",
    )
    m = margins.margins
    if not margins.any_stable:
        return Section(
            key="margins",
            title="Margins",
            explanation=(*explanation, f"No margins: {m.reason}."),
        )
    classical = Table(
        key=f"{key}-classical",
        caption=f"Loop-at-a-time margins at the wheel torques ({what})",
        columns=(
            Column("channel", "text"),
            Column("gain margin, lower (dB)"),
            Column("gain margin, upper (dB)"),
            Column("phase margin (deg)"),
            Column("at (rad/s)"),
            Column("delay margin (s)"),
            *((Column("delay margin (whole samples)"),) if margins.digital else ()),
        ),
        rows=tuple(
            (
                ch.name,
                ch.gain_margin_lower_db,
                ch.gain_margin_upper_db,
                ch.phase_margin_deg,
                ch.phase_margin_frequency,
                ch.delay_margin_s,
                *((ch.delay_margin_whole_samples,) if margins.digital else ()),
            )
            for ch in m.classical["input"].channels
        ),
        note="inf: no gain change in that direction destabilises the loop (no phase crossing).",
    )
    missing = []
    if not m.classical["input"].stable:
        missing.append(
            f"No loop-at-a-time margins at the wheel torques: {m.classical['input'].reason}."
        )
    rows = []
    for location, label in (("input", "wheel torques"), ("output", "states")):
        d = m.disk[location]
        if not d.stable:
            missing.append(f"No disk margins at the {label}: {d.reason}.")
            continue
        worst = min(d.channels, key=lambda c: c.alpha)
        name = d.names[d.channels.index(worst)]
        for kind, disk, upper in (
            (f"loop-at-a-time (worst: {name})", worst, None),
            ("multiloop", d.multiloop, d.multiloop_alpha_upper),
        ):
            low, high = disk.gain_margin_db
            rows.append(
                (label, kind, disk.alpha, upper, low, high, disk.phase_margin_deg, disk.frequency)
            )
    disk = Table(
        key=f"{key}-disk",
        caption=f"Balanced disk margins ({what})",
        columns=(
            Column("location", "text"),
            Column("kind", "text"),
            Column("alpha"),
            Column("alpha, upper bound"),
            Column("gain margin, lower (dB)"),
            Column("gain margin, upper (dB)"),
            Column("phase margin (deg)"),
            Column("at (rad/s)"),
        ),
        rows=tuple(rows),
        note="The multiloop alpha is guaranteed (mu upper bound); factors of the size of its "
        "upper bound destabilise the loop.",
    )
    figure = Figure(
        f"{key}-figure",
        f"Margins of the {what}: Nichols chart of each wheel-torque loop (the others "
        "closed), and disk margins over frequency at the plant input and output.",
        figure_png(margins.plot()),
    )
    items = [figure]
    if m.classical["input"].stable:
        items.append(classical)
    if rows:
        items.append(disk)
    return Section(
        key="margins",
        title="Margins",
        explanation=(*explanation, *missing),
        items=tuple(items),
    )
