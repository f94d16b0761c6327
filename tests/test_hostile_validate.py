"""raycast validate on hostile scenes: outside Mitsuba's range is reported as not tested, a scene given twice is
checked twice, and success is quiet (no Mitsuba log lines, no NumPy warnings)."""

import json

import pytest

from validation_fixtures import require_mitsuba

require_mitsuba()

from raycast.cli import main  # noqa: E402
from validation.runner import NOT_TESTED, outside_mitsuba, scene_names  # noqa: E402

pytestmark = pytest.mark.validation

SCENE = """
[camera]
resolution = [6, 6]
[[spheres]]
center = [0, 0, {z}]
radius = {r}
[[lights]]
{light}
"""
HUGE = SCENE.format(z="1e300", r="1e299", light="direction = [1, 1, -1]")
SCALED_UP = SCENE.format(z="5e200", r="1e200", light="position = [-3e200, 0, 0]")
SCALED_DOWN = SCENE.format(z="5e-200", r="1e-200", light="position = [-3e-200, 0, 0]")
TINY = SCENE.format(z="5", r="1e-12", light="direction = [1, 1, -1]")
NEAR = SCENE.format(z="5e-12", r="1e-12", light="direction = [1, 1, -1]")
WIDE = SCENE.format(z="5", r="1", light="direction = [1, 1, -1]").replace("[camera]", "[camera]\nfocal_length = 1e-300")
BRIGHT = SCENE.format(z="5", r="1", light="direction = [1, 1, -1]\nintensity = 1e308")


@pytest.mark.parametrize("kind", ["geometry", "shading"])
@pytest.mark.parametrize("text", [HUGE, SCALED_UP, SCALED_DOWN, NEAR, WIDE, BRIGHT],
                         ids=["centre 1e300", "scaled 1e200", "scaled 1e-200", "within the near clip",
                              "field of view 180", "pi L beyond float32"])
def test_a_scene_outside_mitsubas_range_is_reported_as_not_tested(tmp_path, capfd, kind, text):
    scene = tmp_path / "huge.toml"
    scene.write_text(text)
    out = tmp_path / "out.json"
    report = tmp_path / "report"
    assert main(["validate", kind, str(scene), "--variant", "scalar_rgb", "--json", str(out), "--report",
                 str(report)]) == NOT_TESTED == 3  # neither a pass (0) nor a failure (1)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err.startswith("huge: NOT TESTED (outside Mitsuba's range: "), captured
    assert len(captured.err.splitlines()) == 1, captured.err
    (result,) = json.loads(out.read_text()).values()
    assert result["passed"] is None and result["not_tested"].startswith("outside Mitsuba's range: ")
    for index in ("index.md", "index.html"):  # the report says what NOT TESTED means, not only a heading
        text = (report / index).read_text(encoding="utf-8")
        assert "1 scene: 0 passed, 0 failed, 1 not tested" in text and "huge: NOT TESTED (outside Mitsuba" in text
        assert "neither a pass nor a failure" in text and "exits with code 3" in text
    assert "NOT TESTED: outside Mitsuba's range" in (report / f"{kind}.md").read_text(encoding="utf-8")


def test_mitsubas_range_is_the_lengths_float32_can_square(tmp_path):
    from reference import load_scene

    for text, inside in ((HUGE, False), (SCALED_UP, False), (SCALED_DOWN, False), (TINY, True), (NEAR, False),
                         (SCENE.format(z="1e18", r="1", light="direction = [1, 1, -1]"), True),
                         (SCENE.format(z="5", r="1", light="position = [5e18, 0, 0]"), False)):
        scene_file = tmp_path / "s.toml"
        scene_file.write_text(text)
        assert (outside_mitsuba(load_scene(scene_file)) == "") == inside, text


def test_a_scene_given_twice_is_checked_and_reported_twice(tmp_path, capfd):
    scene = tmp_path / "b.toml"
    scene.write_text(SCENE.format(z="5", r="1", light="direction = [1, 1, -1]"))
    out = tmp_path / "out.json"
    assert main(["validate", "geometry", str(scene), str(scene), "--variant", "scalar_rgb", "--json", str(out)]) == 0
    assert list(json.loads(out.read_text())) == ["b", "b_2"]
    lines = capfd.readouterr().err.splitlines()
    assert [line.split(":")[0] for line in lines[:2]] == ["b", "b_2"], lines
    assert lines[2:] == [] or lines[2].startswith(("note: this check rejects", "warning: this check rejects")), lines
    assert list(scene_names(["x/b.toml", "y/b.toml", "x/b.toml", "b.toml"])) == ["x_b", "y_b", "x_b_2", "b"]


def test_a_tiny_sphere_validates_without_mitsubas_log_lines(tmp_path, capfd):
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    assert main(["validate", "geometry", str(scene), "--variant", "scalar_rgb"]) == 0
    captured = capfd.readouterr()
    assert captured.out == "" and "WARN" not in captured.err and "\x1b" not in captured.err, captured
    assert captured.err.startswith("tiny: pass")


@pytest.fixture(scope="module")
def spectral_variant():
    from validation import spectral
    from validation.mitsuba.variant import choose_variant, use_variant

    variant, _ = choose_variant(None, spectral.SPECTRAL_VARIANTS)
    use_variant(variant)
    return variant


@pytest.mark.parametrize("side", [1, 8, 16])
def test_the_white_control_passes_at_any_resolution(spectral_variant, side):
    from validation import spectral

    observers = spectral.Observer.at(1.0), spectral.Observer.at(spectral.MITSUBA_TABLE_STEP)
    record = spectral.white_control(spectral_variant, *observers, side).record
    assert record["passed"], record
    assert record["resolution"] == [max(side, spectral.WHITE_CONTROL_MIN_SIDE)] * 2
    assert 0 < record["fully_lit_pixels"] < record["lit_pixels"]
    assert record["fully_lit_delta_e2000_p95"] < record["delta_e2000_p95"]  # the edge pixels hold the largest
