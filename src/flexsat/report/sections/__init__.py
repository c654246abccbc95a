"""The study report's sections, one module each, built from the study's result objects.

Each function takes the results it shows (:class:`~flexsat.modal.ModalAnalysis`,
:class:`~flexsat.design.Design`, :class:`~flexsat.design.compare.DesignComparison`,
:class:`~flexsat.report.results.SimulationResults`, :class:`~flexsat.robustness.RobustnessStudy`)
and returns a :class:`~flexsat.report.document.Section`; the paper's published values come from
:mod:`flexsat.report.paper`.
"""

from flexsat.report.sections._common import paper_match
from flexsat.report.sections.campaign import campaign_section
from flexsat.report.sections.comparison import comparison_section, decoupling_section
from flexsat.report.sections.design import design_section
from flexsat.report.sections.glance import about_section, at_a_glance, what_holds
from flexsat.report.sections.implementation import implementation_section
from flexsat.report.sections.manoeuvres import simulation_section
from flexsat.report.sections.margins import margins_section
from flexsat.report.sections.open_loop import open_loop_section
from flexsat.report.sections.robustness import robustness_section
from flexsat.report.sections.tuning import tuning_section
from flexsat.report.sections.verdict import verdict_paragraph, verdict_section

__all__ = [
    "about_section",
    "at_a_glance",
    "campaign_section",
    "comparison_section",
    "decoupling_section",
    "design_section",
    "implementation_section",
    "margins_section",
    "open_loop_section",
    "paper_match",
    "robustness_section",
    "simulation_section",
    "tuning_section",
    "verdict_paragraph",
    "verdict_section",
    "what_holds",
]
