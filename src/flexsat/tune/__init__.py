"""Design to requirements (issue 15 item 3): ``flexsat tune``'s search and its result.

:func:`tune` searches the free choices of the ``[design]`` (axis eigenvalues inside the region
the ``[requirements]`` allow, the panel modes' treatment, the decoupling sets, the EA method)
for a design that meets every requirement, cheap checks first, and improves the ``[tune]``
objective among those that do; :class:`TuneResult` holds every candidate, the winner (or the
best compromise and the requirements that block it), its ``[design]`` as TOML
(:func:`design_toml`), the history table and the Pareto figure (``.plot()``).
"""

from __future__ import annotations

from flexsat.tune.options import OBJECTIVES, TuneOptions, tune_options_from_config
from flexsat.tune.result import Candidate, Choice, TuneResult, design_toml
from flexsat.tune.search import robust_stability, tune

__all__ = [
    "OBJECTIVES",
    "Candidate",
    "Choice",
    "TuneOptions",
    "TuneResult",
    "design_toml",
    "robust_stability",
    "tune",
    "tune_options_from_config",
]
