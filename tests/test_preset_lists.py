"""``--presets`` of walk is checked as table3's is (issue 23, defect 14)."""

from __future__ import annotations

import pytest

from t2biped.cli import main


@pytest.mark.parametrize("command", ["walk", "table3"])
@pytest.mark.parametrize("presets, message", [
    (",", "--presets: give at least one of paper, calibrated"),
    ("paper,paper", "--presets: a preset is listed twice (paper,paper)"),
    ("paper, calibrated ,paper", "a preset is listed twice"),
    ("nosuch", "--presets: unknown fuzzy preset 'nosuch'"),
    ("missing.toml", "--presets: unknown fuzzy preset 'missing.toml'"),
])
def test_bad_preset_lists_are_usage_errors_before_any_run(tmp_path, capsys, command, presets, message):
    out = tmp_path / "o"
    assert main([command, "--seeds", "1", "--presets", presets, "--jobs", "1", "--no-progress",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert message in err
    assert not out.exists()


def test_a_tuned_preset_file_is_accepted_in_walk_presets(tmp_path):
    from t2biped.experiments.cli import preset_list
    from t2biped.fuzzy.preset import PRESET_DIR

    path = tmp_path / "mine.toml"
    path.write_text((PRESET_DIR / "calibrated.toml").read_text())
    assert preset_list(f"paper,{path}") == ["paper", str(path)]
