"""Report sections from hand-made results: the paper's values and differences land right."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat.modal import ModalAnalysis, Mode
from flexsat.report.results import NotComputed
from flexsat.report.sections import open_loop_section, paper_match, robustness_section
from flexsat.robust import MuResponse, StabilityMargin, block_structure
from flexsat.robustness import RobustnessStudy


def _mode(name: str, kind: str, eigenvalue: complex, damping: float) -> Mode:
    return Mode(
        name, kind, eigenvalue, eigenvalue.conjugate(), damping, abs(eigenvalue),
        shares=np.zeros(5), vector=np.zeros(2),
    )  # fmt: skip


def _sweep(upper: float, lower: float, frequency: float) -> MuResponse:
    # Two frequencies: the peak at ``frequency``, a lower value elsewhere.
    omega = np.array([frequency / 10, frequency])
    return MuResponse(
        omega=omega,
        upper=np.array([upper / 2, upper]),
        lower=np.array([lower / 2, lower]),
        perturbations=np.zeros((2, 1, 1)),
        structure=None,
    )


def _study(rs: MuResponse, np_: MuResponse, rp: MuResponse) -> RobustnessStudy:
    return RobustnessStudy(
        name="test",
        parameters=(),
        robust_stability=rs,
        nominal_performance=np_,
        robust_performance=rp,
        stability_margin=_margin(1 / rs.peak_upper, rs.critical_frequency),
        note=None,
    )


def _margin(size: float, frequency: float) -> StabilityMargin:
    # A destabilising unmodelled-dynamics block of ``size`` at ``frequency``, bounds 0.1 % apart.
    return StabilityMargin(
        margin_bounds=(size * 0.999, size),
        critical_frequency=frequency,
        real_parameters=np.zeros(0),
        complex_blocks=(size * np.eye(1),),
        perturbation=size * np.eye(1),
        pole=1j * frequency,
        pole_distance=0.0,
        destabilised=True,
        omega=np.array([frequency]),
        mu_upper=np.array([1 / size]),
        mu_lower=np.array([1 / size]),
        mu_peak_bound=1 / (size * 0.999),
        omega_limits=(0.0, np.inf),
        structure=block_structure([[1, 1]]),
    )


def test_open_loop_rows_match_the_nearest_published_mode():
    modes = (
        _mode("roll", "orbital", complex(0.0294, 0.0), -1.0),
        _mode("bending 1 antisymmetric", "bending", complex(0.0, 27.70), 0.0),
        _mode("bending 1 symmetric", "bending", complex(0.0, 35.74), 0.0),
    )
    modal = ModalAnalysis(modes=modes, coupling=np.zeros((3, 5)))
    table = open_loop_section(modal, paper_study=True).items[0]
    rows = {row[0]: row for row in table.rows}
    # Roll: 0.0294 against the paper's 0.0291 is +1.03 %.
    assert rows["roll"][3] == complex(0.0291, 0.0)
    assert rows["roll"][4] == pytest.approx(0.0003 / 0.0291)
    assert rows["roll"][9] == pytest.approx(0.0003 / 0.0291)
    # The paper's single flexion mode (27.7 rad/s) is the antisymmetric one, not the 35.7.
    assert rows["bending 1 antisymmetric"][3] == complex(0.0, 27.7)
    assert rows["bending 1 symmetric"][3:5] == (None, None)
    assert set(paper_match(modes, [], "natural_frequency")) == set()


def test_robustness_beside_the_paper():
    robustness = _study(
        _sweep(0.99, 0.98, 27.7 * 1.1), _sweep(0.5, 0.5, 1.0), _sweep(1.2, 1.1, 2.0)
    )
    comparison = {"ea": robustness, "lqr": NotComputed("error", "not stable")}
    section = robustness_section(robustness, comparison, paper_study=True)
    figure, margin, peaks = section.items[:3]
    assert figure.key == "figure-7-mu"
    # the margin reported is the certified one, not 1 / the grid's peak
    lower, upper, gap, frequency, verdict = margin.rows[0]
    assert (lower, upper) == pytest.approx((0.999 / 0.99, 1 / 0.99))
    assert gap == pytest.approx(1e-3) and frequency == pytest.approx(27.7 * 1.1)
    assert verdict == "yes"
    rs, np_, rp = peaks.rows
    assert rs[5] is True and rp[5] is False and np_[5] is True  # below 1?
    assert rs[7] == pytest.approx(0.09 / 0.9)  # 0.99 against "about 0.9"
    assert rs[8] == pytest.approx(0.1)  # 10 % above the flexion frequency
    assert rp[4] == pytest.approx(1 / 1.2)
    comparison_table = section.items[-1]
    assert comparison_table.rows[0] == ("RS peak, upper bound", 0.99, None)
    assert "LQR: not stable" in comparison_table.note


@pytest.mark.parametrize(
    ("robustness", "text"),
    [
        (NotComputed("skipped", "no [robustness]"), "Not run: no [robustness]."),
        (NotComputed("failed", "boom"), "FAILED: boom"),
    ],
)
def test_robustness_not_run_is_said(robustness, text):
    section = robustness_section(robustness, {})
    assert section.items == ()
    assert section.explanation[-1] == text


def test_a_margin_below_1_is_said_in_the_margin_table():
    robustness = _study(_sweep(1.3, 1.2, 5.0), _sweep(0.5, 0.5, 1.0), _sweep(1.5, 1.4, 2.0))
    margin = robustness_section(robustness, {"ea": robustness}).items[1]
    lower, upper, _, frequency, verdict = margin.rows[0]
    assert upper == pytest.approx(1 / 1.3) and frequency == 5.0
    assert lower == pytest.approx(0.999 / 1.3)  # _margin: bounds 0.1 % apart
    assert verdict.startswith("NO")


def test_rs_peak_is_the_certified_bound_where_the_grid_stopped_above_it():
    """A grid whose RS solve stopped above the margin's certified bound (a user's loop with a
    drive angle, a repeated real scalar of 8: grid 1.68 at 26.3 rad/s, certified 0.974, margin
    [1.027, 10.47]): the peaks table, its verdict and the comparison say the certified bound,
    so that they agree with the margin's "robustly stable"; the note gives the grid's."""
    import dataclasses

    robustness = _study(_sweep(1.68, 1e-30, 26.3), _sweep(0.5, 0.5, 1.0), _sweep(1.07, 0.9, 2.0))
    certified = dataclasses.replace(
        robustness.stability_margin, margin_bounds=(1.027, 10.47), mu_peak_bound=1 / 1.027
    )
    robustness = dataclasses.replace(robustness, stability_margin=certified)
    assert robustness.robust_stable is True
    assert robustness.robust_stability_peak == pytest.approx(1 / 1.027)
    section = robustness_section(robustness, {"ea": robustness})
    _, margin, peaks = section.items[:3]
    assert margin.rows[0][-1] == "yes"
    rs = peaks.rows[0]
    assert rs[1] == pytest.approx(1 / 1.027) and rs[5] is True  # below 1, as the margin says
    assert "1.68" in peaks.note and "26.3" in peaks.note
    assert section.items[-1].rows[0][1] == pytest.approx(1 / 1.027)
    # where the grid's bound is the smaller one, it stays
    tight = _study(_sweep(0.5, 0.49, 3.0), _sweep(0.5, 0.5, 1.0), _sweep(0.6, 0.5, 2.0))
    assert tight.robust_stability_peak == 0.5
    assert robustness_section(tight, {"ea": tight}).items[2].note == ""


def test_margins_section_shows_the_margins():
    import control

    from flexsat.report.sections import margins_section
    from flexsat.robust import margins
    from flexsat.robustness import LoopMargins

    # Doyle's spinning body (Skogestad & Postlethwaite 2005, 3.7.1): each loop alone has
    # infinite gain margin and 90 deg phase margin, the multiloop disk margin is ~0.0998
    a = 10.0
    plant = control.ss([[0, a], [-a, 0]], np.eye(2), [[1, a], [-a, 1]], 0)
    found = margins(plant, -np.eye(2), feedback="positive", locations=("input", "output"))
    section = margins_section(LoopMargins("spin", {}, found, None))
    figure, classical, disk = section.items
    assert figure.key == "margins-figure"
    for row in classical.rows:
        assert row[2] == np.inf and row[3] == pytest.approx(90.0)
    multiloop = {row[0]: row for row in disk.rows if row[1] == "multiloop"}
    assert multiloop["wheel torques"][2] == pytest.approx(0.0998, abs=1e-4)
