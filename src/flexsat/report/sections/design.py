"""The EA design: the decoupling rules, the eigenvalues requested and obtained, the eigenvector
entries that could only be fitted, the gain and the eigenvalue map; beside the paper's Tables 3
and 4 when the config reproduces the paper."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from flexsat.report import paper
from flexsat.report.document import Column, Figure, Section, Table, figure_png
from flexsat.report.sections._common import (
    DAMPING_NOISE,
    axis_order,
    beside,
    damping_and_frequency,
    paper_match,
)

if TYPE_CHECKING:
    from flexsat.design import Design, ModeResult
    from flexsat.design.loop import LoopController
    from flexsat.spacecraft import Spacecraft

__all__ = ["design_section", "figure_4"]


def _mode_rows_with_paper(modes: Sequence[ModeResult]) -> list[tuple[Any, ...]]:
    matched = paper_match(modes, paper.TARGETS, "natural_frequency")
    rows = []
    for mode in modes:
        obtained = complex(mode.obtained)
        ref = matched.get(mode.name)
        rows.append(
            (
                mode.name,
                complex(mode.desired),
                obtained,
                None if ref is None else ref.desired,
                *beside(obtained, None if ref is None else ref.obtained),
                *damping_and_frequency(mode, ref),
            )
        )
    return rows


def _own_mode_rows(modes: Sequence[ModeResult]) -> list[tuple[Any, ...]]:
    rows = []
    for mode in modes:
        desired, obtained = complex(mode.desired), complex(mode.obtained)
        miss = abs(obtained - desired) / abs(desired) if desired else None
        rows.append(
            (
                mode.name,
                mode.kind,
                desired,
                obtained,
                miss,
                mode.damping,
                mode.natural_frequency,
            )
        )
    return rows


def _fitted_table(design: Design) -> Table | None:
    """The specified eigenvector entries the dynamics did not allow (None when there are none)."""
    misses = design.assignment.unachieved
    if not misses:
        return None
    names = design.state_names
    rows = tuple(
        (
            complex(m.eigenvalue),
            names[m.state] if m.state < len(names) else str(m.state),
            m.part,
            m.desired,
            m.achieved,
            abs(m.achieved - m.desired),
        )
        for m in sorted(misses, key=lambda m: -abs(m.achieved - m.desired))
    )
    return Table(
        key="fitted-entries",
        caption="Eigenvector entries fitted, not forced (largest miss first)",
        columns=(
            Column("eigenvalue (rad/s)", "eigenvalue"),
            Column("state", "text"),
            Column("part", "text"),
            Column("desired"),
            Column("obtained"),
            Column("miss |obtained - desired|"),
        ),
        rows=rows,
        note="Each entry was asked of the desired eigenvector by a decoupling rule; the "
        "achievable eigenvectors of that eigenvalue tie it to others, so the design fitted it "
        "by least squares. Entries are those of the normalised eigenvector (state units).",
    )


def figure_4(design: Design, *, paper_study: bool = False) -> Figure:
    """Figure 4, the design's eigenvalue map, as a report figure.

    Parameters
    ----------
    design : Design
        The EA design.
    paper_study : bool, optional
        True: named as the paper's Figure 4; False: the spacecraft's own
        eigenvalue map (key ``eigenvalue-map``).

    Returns
    -------
    Figure
    """
    return Figure(
        "figure-4-eigenvalues" if paper_study else "eigenvalue-map",
        ("Figure 4 — o" if paper_study else "O")
        + "pen-loop (x) and closed-loop (o) eigenvalues of the EA design in the "
        "complex plane, coloured by mode: left all modes on symmetric-log axes (the panel "
        "modes sit 1e3 to 1e4 times higher than the attitude modes), right the slow attitude "
        "modes.",
        figure_png(design.plot()),
    )


def _unachieved(design: Design, *, paper_study: bool = False) -> str:
    """A sentence on the eigenvector entries the dynamics did not allow ("" when none)."""
    misses = design.assignment.unachieved
    if not misses:
        return ""
    largest = f"{max(abs(m.achieved - m.desired) for m in misses):.3g}"
    if not paper_study:
        where = sorted({design.state_names[m.state] for m in misses})
        return (
            f"{len(misses)} specified eigenvector entries ({', '.join(where)}) are tied to "
            "others by the dynamics and could only be fitted, not forced (largest miss "
            f"{largest}, table below); this is why some decoupling couplings are small but "
            "not zero."
        )
    return (
        f"{len(misses)} specified eigenvector entries are tied to others by the panel "
        f"dynamics and could only be fitted, not forced (largest miss {largest}); this is why "
        "some Table 3 couplings below are small but not zero."
    )


def _pair_rows(eigenvalues: Any) -> list[tuple[Any, ...]]:
    """One row per conjugate pair or real eigenvalue: the eigenvalue, damping, |lambda|."""
    import numpy as np

    rows = []
    for z in sorted(
        (complex(z) for z in np.asarray(eigenvalues) if z.imag >= 0), key=lambda z: abs(z)
    ):
        size = abs(z)
        rows.append((z, -z.real / size if size else 1.0, size))
    return rows


_EIGEN = (
    Column("eigenvalue (rad/s)", "eigenvalue"),
    Column("damping ratio", zero_below=DAMPING_NOISE),
    Column("|λ| (rad/s)"),
)


def _output_items(design: Design) -> tuple[list[str], list[Table]]:
    """Static output feedback: which eigenvalues were assigned, where the others went, K_y."""
    assigned = Table(
        key="output-feedback-assigned",
        caption="Static output feedback u = K_y y: the eigenvalues assigned, requested and "
        "obtained",
        columns=(
            Column("requested (rad/s)", "eigenvalue"),
            Column("obtained (rad/s)", "eigenvalue"),
            Column("relative error"),
        ),
        rows=tuple(design.assigned()),
    )
    others = Table(
        key="output-feedback-others",
        caption="Where the other eigenvalues went (not assigned: the panel modes under K_y)",
        columns=_EIGEN,
        rows=tuple(_pair_rows(design.assignment.other_eigenvalues)),
    )
    gain = Table(
        key="output-gain",
        caption="The gain K_y of u = K_y y (N m per rad of the star tracker angles, N m per "
        "rad/s of the gyro rates)",
        columns=(Column("torque", "text"), *(Column(n) for n in design.output_names)),
        rows=tuple(
            (name, *row.tolist())
            for name, row in zip(("Tx", "Ty", "Tz"), design.output_gain, strict=True)
        ),
    )
    text = [
        "Feedback: static output feedback on what the sensors measure (star tracker angles, "
        f"gyro rates), u = K_y y. The {len(design.assigned())} eigenvalues of the three "
        "attitude pairs are assigned with their eigenvectors (p = 6 outputs); the panel modes "
        "are neither assigned nor kept and go where K_y puts them (below). The gain on the "
        "state above is K_y C."
    ]
    return text, [assigned, others, gain]


def _observer_items(controller: LoopController) -> tuple[list[str], list[Table]]:
    """The observer-based controller: what it is, the filter's eigenvalues."""
    digital = controller.digital
    where = (
        f"Phi - L C in z (T = {controller.sample_time:g} s), shown as s = ln z / T"
        if digital
        else "A - L C"
    )
    values = controller.observer_eigenvalues
    if digital:
        import numpy as np

        values = np.log(values[values != 0]) / controller.sample_time
    table = Table(
        key="observer-eigenvalues-digital" if digital else "observer-eigenvalues",
        caption=f"The Kalman filter's eigenvalues ({where})",
        columns=_EIGEN,
        rows=tuple(_pair_rows(values)),
    )
    text = [
        f"Controller that flies: {controller.loop}. The state-feedback gain above acts on a "
        "steady-state Kalman filter's estimate of the state from the star tracker's angles and "
        "the gyros' rates (their noise in section Implementation). By separation the loop's "
        "eigenvalues are the state-feedback loop's (the attitude modes where requested, the "
        f"panel modes kept) and the filter's ({where}, below); the mu-analysis, the margins and "
        "the campaigns are of this whole loop."
    ]
    return text, [table]


def _loop_items(
    design: Design, spacecraft: Spacecraft | None, controllers: Sequence[LoopController]
) -> tuple[list[str], list[Table | Figure]]:
    """What the loop that flies adds to the design: output feedback, the observer, the
    integrators, and Table 3 measured on the whole loop."""
    from flexsat.design.loop import loop_decoupling

    text: list[str] = []
    items: list[Table | Figure] = []
    if design.output_gain is not None:
        more_text, more = _output_items(design)
        text += more_text
        items += more
    observers = [c for c in controllers if c.feedback == "observer"]
    for controller in observers:
        more_text, more = _observer_items(controller)
        text += more_text if controller is observers[0] else []
        items += more
    if design.integral_gain is not None:
        text.append(
            "Integral action: three attitude-error integrators z' = q_a - r (u += K_i z), "
            "their eigenvalues assigned with the others; the digital controller integrates "
            "z_{k+1} = z_k + T (q_a,k - r_k)."
        )
    dynamic = [c for c in controllers if c.feedback != "state" or c.integral or c.digital]
    if spacecraft is not None and dynamic and design.decoupling:
        couplings = [loop_decoupling(spacecraft, design, c) for c in dynamic]
        columns = [Column("mode", "text"), Column("decoupled from", "text"),
                   Column("state feedback A + B K")]  # fmt: skip
        columns += [
            Column(f"whole loop, {'digital' if c.digital else 'continuous'}") for c in dynamic
        ]
        rows = tuple(
            (first.mode, first.source, first.state_feedback, *(c[i].whole_loop for c in couplings))
            for i, first in enumerate(couplings[0])
        )
        items.append(
            Table(
                key="loop-decoupling",
                caption="Table 3's decoupling measured on the whole loop's eigenvectors (plant "
                "states part) beside the state feedback's",
                columns=tuple(columns),
                rows=rows,
                note="max |v[from]| / |v[mode]| on the attitude mode's eigenvector; a repeated "
                "eigenvalue's eigenspace gives its vector nearest the design's.",
            )
        )
    return text, items


def _own_design_section(
    design: Design,
    input_names: Sequence[str],
    spacecraft: Spacecraft | None = None,
    controllers: Sequence[LoopController] = (),
) -> Section:
    """The design of a spacecraft that does not reproduce the paper: nothing of the paper."""
    rules = design.options.decoupling
    rule_table = Table(
        key="decoupling-rules",
        caption="Decoupling rules used: each manoeuvre mode must not move these",
        columns=(Column("mode", "text"), Column("decoupled from", "text")),
        rows=tuple((axis, ", ".join(rules[axis]) or "—") for axis in sorted(rules, key=axis_order)),
        note="A rule puts zeros in the desired eigenvector of the mode at the coordinates of "
        "the other modes; what the dynamics cannot give is fitted by least squares.",
    )
    eigenvalues = Table(
        key="closed-loop-eigenvalues",
        caption="Closed-loop eigenvalues: requested and obtained",
        columns=(
            Column("mode", "text"),
            Column("kind", "text"),
            Column("requested (rad/s)", "eigenvalue"),
            Column("obtained (rad/s)", "eigenvalue"),
            Column("miss |Δλ|/|λ|", "percent"),
            Column("damping ratio", zero_below=DAMPING_NOISE),
            Column("natural frequency (rad/s)"),
        ),
        rows=tuple(_own_mode_rows(design.modes)),
        note="Requested: the [design] eigenvalues (or those of its per-axis requirements) for "
        "the attitude modes, the open-loop ones for the panel modes it keeps. Obtained: the "
        "eigenvalues of the closed loop with the design's gain.",
    )
    gain = Table(
        key="gain",
        caption="The gain K of u = K x (N m per rad, m, rad/s or m/s of each state)",
        columns=(Column("torque", "text"), *(Column(name) for name in design.state_names)),
        rows=tuple(
            (name, *row.tolist()) for name, row in zip(input_names, design.gain, strict=True)
        ),
    )
    explanation = [
        "Eigenstructure assignment chooses the closed-loop eigenvalues (how fast and how damped "
        "each mode is) and also the eigenvectors (which coordinates each mode moves). The "
        "attitude modes get the requested eigenvalues; the panel modes keep their open-loop "
        "ones; and each attitude mode's eigenvector is asked not to move the coordinates of "
        f"its decoupling rules. Method: {design.options.method}.",
        "The gain is static state feedback u = K x with the three wheel torques as inputs "
        "(the closed loop is A + B K). The condition number of the closed-loop eigenvector "
        "matrix measures how sensitive the eigenvalues are to model errors (1 is ideal).",
    ]
    unachieved = _unachieved(design, paper_study=False)
    fitted = _fitted_table(design)
    explanation.append(
        unachieved or "Every specified eigenvector entry was obtained exactly (none fitted)."
    )
    loop_text, loop_items = _loop_items(design, spacecraft, controllers)
    return Section(
        key="design",
        title="Eigenstructure-assignment design",
        explanation=(*explanation, *loop_text),
        items=(
            rule_table,
            eigenvalues,
            *(() if fitted is None else (fitted,)),
            gain,
            *loop_items,
            figure_4(design, paper_study=False),
        ),
    )


def design_section(
    design: Design,
    input_names: Sequence[str],
    *,
    paper_study: bool = False,
    spacecraft: Spacecraft | None = None,
    controllers: Sequence[LoopController] = (),
) -> Section:
    """The EA design: decoupling rules, eigenvalues requested and obtained, the gain, its map.

    Parameters
    ----------
    design : Design
        From :func:`flexsat.design.design` (its options carry the rules and the method; its
        ``plot`` draws the eigenvalue map).
    input_names : sequence of str
        Row names of the gain.
    paper_study : bool, optional
        True when the config reproduces the paper: the rules beside Table 3, the eigenvalues
        beside Table 4 and the map as Figure 4. False: the design alone, with the entries
        fitted and not forced listed.
    spacecraft : Spacecraft, optional
        The design's model, for Table 3 measured on the whole loop.
    controllers : sequence of LoopController, optional
        The controllers that fly (continuous, digital;
        :func:`flexsat.design.loop.study_controller`): the observer's eigenvalues, and Table 3
        on each whole loop when it is not plain state feedback. Output feedback is shown from
        ``design`` itself.

    Returns
    -------
    Section
    """
    if not paper_study:
        return _own_design_section(design, input_names, spacecraft, controllers)
    rules = design.options.decoupling
    method = design.options.method
    unachieved = _unachieved(design, paper_study=True)
    published = {rule.mode: rule.decoupled_from for rule in paper.DECOUPLING}
    rule_rows = []
    for axis in sorted(set(rules) | set(published), key=axis_order):
        used = tuple("flexion" if k == "bending" else k for k in rules.get(axis, ()))
        ref = published.get(axis, ())
        rule_rows.append(
            (axis, ", ".join(used) or "—", ", ".join(ref) or "—", set(used) == set(ref))
        )
    table_3 = Table(
        key="table-3-decoupling-rules",
        caption="Table 3 — decoupling rules used: each manoeuvre mode must not move these",
        columns=(
            Column("mode", "text"),
            Column("decoupled from (this design)", "text"),
            Column("decoupled from (paper)", "text"),
            Column("as in the paper"),
        ),
        rows=tuple(rule_rows),
        note="A rule puts zeros in the desired eigenvector of the mode at the coordinates of "
        "the other modes; what the dynamics cannot give is fitted by least squares.",
    )
    table_4 = Table(
        key="table-4-eigenvalues",
        caption="Table 4 — desired and obtained closed-loop eigenvalues, beside the paper's",
        columns=(
            Column("mode", "text"),
            Column("desired (rad/s)", "eigenvalue"),
            Column("obtained (rad/s)", "eigenvalue"),
            Column("paper desired (rad/s)", "eigenvalue"),
            Column("paper obtained (rad/s)", "eigenvalue"),
            Column("difference from paper |Δλ|/|λ|", "percent"),
            Column("damping ratio", zero_below=DAMPING_NOISE),
            Column("paper damping"),
            Column("natural frequency (rad/s)"),
            Column("paper natural frequency (rad/s)"),
            Column("difference", "percent"),
        ),
        rows=tuple(_mode_rows_with_paper(design.modes)),
        note="The paper prints 4.00e+001 rad/s as the torsion natural frequency, a typo for "
        "4.00e+002 (its eigenvalue column says 0 ± 4.0000e+002i); the corrected value is used.",
    )
    gain = Table(
        key="gain",
        caption="The gain K of u = K x (N m per rad, m, rad/s or m/s of each state)",
        columns=(Column("torque", "text"), *(Column(name) for name in design.state_names)),
        rows=tuple(
            (name, *row.tolist()) for name, row in zip(input_names, design.gain, strict=True)
        ),
        note="The paper does not publish its gain.",
    )
    explanation = [
        "Eigenstructure assignment chooses the closed-loop eigenvalues (how fast and how damped "
        "each mode is) and also the eigenvectors (which coordinates each mode moves). The "
        "attitude modes get the desired eigenvalues; the panel modes keep their open-loop ones, "
        "as in the paper; and each attitude mode's eigenvector is asked not to move the "
        f"coordinates listed in Table 3. Method: {method}.",
        "The gain is static state feedback u = K x with the three wheel torques as inputs "
        "(the closed loop is A + B K). The condition number of the closed-loop eigenvector "
        "matrix measures how sensitive the eigenvalues are to model errors (1 is ideal).",
    ]
    if unachieved:
        explanation.append(unachieved)
    loop_text, loop_items = _loop_items(design, spacecraft, controllers)
    return Section(
        key="design",
        title="Eigenstructure-assignment design",
        explanation=(*explanation, *loop_text),
        items=(table_3, table_4, gain, *loop_items, figure_4(design, paper_study=True)),
    )
