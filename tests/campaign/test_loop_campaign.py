"""A campaign's samples under the nominal observer-based controller: the eigenvalues of each
sampled spacecraft's whole loop (plant + Kalman filter + gain), computed here directly from the
sample's parameters (``perturb`` + ``build``, closed by the same controller)."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat import study
from flexsat.campaign import build_campaign, evaluate_samples
from flexsat.design import design
from flexsat.design.loop import study_controller
from flexsat.spacecraft import PARAMETERS, build, perturb


def test_sample_eigenvalues_are_the_whole_observer_loop(observer_config):
    spec, settings = build_campaign(observer_config, samples=4)
    context = spec.context
    assert settings.compute == "eigenvalues"
    assert context.controller.feedback == "observer" and not context.controller.digital
    assert context.loop.startswith("observer-based (steady-state Kalman filter)")
    rows = evaluate_samples(spec, np.arange(4)).to_pylist()
    loaded = study.load(observer_config)
    controller = study_controller(loaded, design(loaded.spacecraft, loaded.design))
    names = [name for name in rows[0] if name in PARAMETERS]
    assert set(names) == set(settings.parameters)
    for row in rows:
        sample = build(perturb(loaded.config.params, {name: row[name] for name in names}))
        eigenvalues = controller.eigenvalues(*sample.state_matrices())
        # plant and filter: twice the plant's states
        assert eigenvalues.size == 2 * 2 * sample.n_coordinates
        damping = -eigenvalues.real / np.abs(eigenvalues)
        assert row["max_real_part"] == pytest.approx(eigenvalues.real.max(), rel=1e-9)
        assert row["worst_damping"] == pytest.approx(damping.min(), rel=1e-9, abs=1e-12)
        assert row["stable"] is bool(np.all(eigenvalues.real < 0))
