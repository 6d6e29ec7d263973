"""The steps of ``pedcert demo`` on their typed context: each writes its files and fills its fields."""

from __future__ import annotations

import importlib.util

import pytest

from pedcert.corridors import REGIONS, FitResult
from pedcert.impact import load_run
from pedcert.posture import PostureResult, posture_targets, solve_posture
from pedcert.procedure.demo import DemoContext, corridors_step, impact_step, posture_step


def test_corridors_step_writes_outputs_and_fills_the_context(tmp_path):
    context = DemoContext(tmp_path)
    summary = corridors_step(context)
    assert "synthetic" in summary and "\n" not in summary
    assert set(context.foam_fits) == {"spoiler", "bumper", "bonnet_leading_edge", "bonnet"}
    assert all(isinstance(f, FitResult) for f in context.foam_fits.values())
    assert set(context.foam_parameters) == set(REGIONS)
    for name in ("corridors.csv", "corridors_fit.png", "gv_foam.k", "fit_bumper.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "SYNTHETIC" in (tmp_path / "corridors.csv").read_text().splitlines()[1]
    ((figure, caption),) = context.figures["corridors"]
    assert figure == tmp_path / "corridors_fit.png" and "corridor" in caption


def test_posture_step_fills_the_context(tmp_path):
    context = DemoContext(tmp_path)
    summary = posture_step(context)
    assert isinstance(context.posture, PostureResult)
    assert "THUMS posture 3" in summary and "\n" not in summary
    for name in ("posture.json", "posture_landmarks.csv", "posture.png"):
        assert (tmp_path / name).exists(), name
    assert [path.name for path, _ in context.figures["posture"]] == ["posture.png"]


def test_impact_step_runs_fc_at_40_kmh_on_the_context_posture(tmp_path):
    context = DemoContext(tmp_path, posture=solve_posture(posture_targets("THUMS", 3)))
    line = impact_step(context)
    assert line.startswith("FC 40 km/h THUMS:3: HCT ") and "\n" not in line
    run = load_run(tmp_path / "impact_FC_40kmh")
    assert run.hct == pytest.approx(0.139, rel=0.05)
    assert all(path.is_file() for path, _ in context.figures["impact"])
    has_pyisomme = importlib.util.find_spec("pyisomme") is not None
    assert (tmp_path / "impact_FC_40kmh" / "isomme").is_dir() == has_pyisomme
    assert ("ISO-MME not written" in line) == (not has_pyisomme)
    assert context.impact_run is not None and context.impact_run.hct == run.hct
