"""The shipped ``walk`` preset is what t2biped.tuning.calibrate_walk gives (issue 22, item 4).

Slow (about 5-8 s: a plan and three 3-step walks), so marked ``slow``."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.fuzzy import load_preset


@pytest.mark.slow
def test_walk_preset_file_is_what_the_procedure_gives():
    from t2biped.tuning.calibrate_walk import walk_preset_dict

    shipped = load_preset("walk").to_dict()
    fresh = load_preset(walk_preset_dict()).to_dict()
    for var in ("hip", "ankle"):
        for label, mm in fresh["inputs"][var]["sets"].items():
            assert np.allclose(shipped["inputs"][var]["sets"][label], mm, atol=1e-9), (var, label)
    for label, (m1, m2) in fresh["output"]["trunk"]["sets"].items():
        assert np.allclose(shipped["output"]["trunk"]["sets"][label], [m1, m2], atol=1e-9), label
    assert shipped["rules"] == fresh["rules"] == load_preset("paper").to_dict()["rules"]


def test_the_walk_fit_recovers_known_centres():
    """Step 3 on targets made by a known blended type-1 rule base gives back its centres."""
    from t2biped.control.trunk import paper_frame_map, set_centres
    from t2biped.gaits.preview import PreviewGaitParams, plan_preview_walk
    from t2biped.robot.params import DEFAULT_PARAMS
    from t2biped.tuning.calibrate import _shifted, rule_basis
    from t2biped.tuning.calibrate_walk import _fit, walk_trunk_targets
    from t2biped.walk.trunk import walk_paths

    paper = load_preset("paper")
    plan = plan_preview_walk(PreviewGaitParams(steps=2))
    fm = paper_frame_map(*walk_paths(plan), paper)
    hip, ankle = _shifted(paper.hip, -fm.hip_shift), _shifted(paper.ankle, -fm.ankle_shift)
    t = walk_trunk_targets(plan, DEFAULT_PARAMS)
    c_true = np.linspace(-0.02, 0.05, 9)
    h, r, f, w = t["x_hip"], t["x_rear"], t["x_front"], t["blend"]
    t["x_trunk"] = ((1 - w) * (r + rule_basis(h - r, f - r, hip, ankle, paper) @ c_true)
                    + w * (f + rule_basis(h - f, r - f, hip, ankle, paper) @ c_true))
    c = _fit(t, hip, ankle, paper, c_true, ridge=1e-2)
    assert np.allclose(c, c_true, atol=1e-6)
    assert set_centres(paper, "trunk").shape == c.shape
