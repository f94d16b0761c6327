"""Every validate report holds pictures for every scene, passing or not, with an index of verdicts."""

from __future__ import annotations

import doctest
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from validation import report_pictures
from validation.report_pictures import Pictures, explained_text, write_index

ROOT = Path(__file__).resolve().parent.parent


class Check:
    def __init__(self, summary, pictures):
        self.summary, self.pictures = summary, pictures


def test_the_docstring_examples_hold():
    failed, tried = doctest.testmod(report_pictures)
    assert tried > 0 and failed == 0


def test_the_console_says_why_a_scene_with_pixels_beyond_its_bound_passes():
    assert explained_text({"silhouette": 3, "shadow_boundary": 4}) == (
        "7 pixels beyond the bound, each explained: 3 by the primary hit's rounding bound at a silhouette, "
        "4 by a shadow segment within Mitsuba's shadow-ray offset")
    assert explained_text({}) == ""


def test_the_index_shows_every_scenes_pictures_and_a_legend_only_where_there_are_pictures(tmp_path):
    ours = np.zeros((6, 8, 3))
    ours[2:4, 2:6] = 0.5
    theirs = ours.copy()
    theirs[2, 2] = 0.9
    codes = np.zeros((6, 8), int)
    codes[2, 2] = 2
    pictures = Pictures(ours, theirs, np.abs(theirs - ours).max(axis=-1), codes, {2: "shadow_boundary"},
                        "absolute error", "pixel centres")
    results = {"lit": Check({"passed": True}, pictures), "inside": Check({"passed": None}, None)}
    write_index(tmp_path, "shading", results, lambda name, s: f"{name}: {s['passed']}")
    index = (tmp_path / "index.md").read_text(encoding="utf-8")
    assert "lit: True" in index and "inside: None" in index and "No pictures" in index
    for name in ("lit_ours.png", "lit_mitsuba.png", "lit_difference.png"):
        assert f"]({name})" in index and (tmp_path / name).is_file()
    assert np.asarray(Image.open(tmp_path / "lit_mitsuba.png"))[2, 2, 0] == round(0.9 * 255)
    assert Image.open(tmp_path / "lit_difference.png").size[0] > 300  # the heat map with its colour bar
    assert "## Legend" in index
    write_index(tmp_path / "none", "shading", {"inside": results["inside"]}, lambda name, s: name)
    assert "Legend" not in (tmp_path / "none" / "index.md").read_text(encoding="utf-8")


@pytest.mark.validation
def test_a_passing_validate_report_holds_pictures(tmp_path):
    pytest.importorskip("mitsuba", reason="mitsuba is not installed (pip install '.[validation]')")
    scene = ROOT / "validation" / "scenes" / "geo_overlap_ties.toml"
    run = subprocess.run([sys.executable, "-m", "raycast", "validate", "geometry", str(scene), "--report",
                          str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "geo_overlap_ties: pass" in run.stderr and "each explained: " in run.stderr  # why it passes
    index = (tmp_path / "index.md").read_text(encoding="utf-8")
    assert "geo_overlap_ties: pass" in index
    for name in ("ours", "mitsuba", "difference"):
        assert (tmp_path / f"geo_overlap_ties_{name}.png").stat().st_size > 0
