"""The convergence study's pieces: the ground truth, the error measures, the Mitsuba points."""

from pathlib import Path

import numpy as np
import pytest

from conftest import make_scene
from validation import convergence, metrics

SCENE = dict(
    spheres=[{"center": [0.2, -0.3, 5.0], "radius": 1.0, "albedo": [1, 0.6, 0.2], "specular": 0.5},
             {"center": [-0.4, 0.4, 6.0], "radius": 1.1, "albedo": [0.2, 0.5, 1.0]}],
    lights=[{"direction": [1, 1, -1]}],
    camera={"resolution": [12, 10]},
)


def test_metrics_on_known_images(rng):
    reference = rng.uniform(0.1, 1.0, (8, 6, 3))
    shifted = reference + 0.25
    assert metrics.rmse(shifted, reference) == pytest.approx(0.25, rel=1e-12)
    assert metrics.max_error(shifted, reference) == pytest.approx(0.25, rel=1e-12)
    expected = np.mean(0.0625 / (reference**2 + metrics.RELATIVE_MSE_EPSILON))
    assert metrics.relative_mse(shifted, reference) == pytest.approx(expected, rel=1e-12)
    one = np.zeros((8, 6, 3))
    one[2, 3, 1] = 1.0
    assert metrics.max_error(one, np.zeros_like(one)) == 1.0
    assert metrics.rmse(one, np.zeros_like(one)) == pytest.approx(np.sqrt(1 / one.size), rel=1e-12)


def test_perceptual_errors_are_zero_for_equal_images_and_grow_with_the_difference(rng):
    reference = rng.uniform(0.0, 1.0, (32, 32, 3))
    same = metrics.errors(reference, reference)
    assert same["flip"] == 0.0 and same["delta_e2000"] == 0.0 and same["rmse"] == 0.0
    small = metrics.errors(np.clip(reference + 0.02, 0, 1), reference)
    large = metrics.errors(np.clip(reference + 0.2, 0, 1), reference)
    assert 0 < small["flip"] < large["flip"] and 0 < small["delta_e2000"] < large["delta_e2000"]


def test_at_resolution_keeps_the_aspect_ratio():
    scene = convergence.at_resolution(make_scene(camera={"resolution": [200, 100]}), 64)
    assert scene.camera.resolution == (64, 32)


def test_pixel_average_above_the_limit_is_the_same_average(monkeypatch):
    """S beyond the scene file's limit is rendered finer and block-averaged: the same S x S points."""
    scene = make_scene(**SCENE)
    direct = convergence.pixel_average(scene, 8)
    monkeypatch.setattr(convergence, "MAX_SAMPLES", 2)
    blocks = convergence.pixel_average(scene, 8)
    np.testing.assert_allclose(blocks, direct, rtol=0, atol=1e-14)


def test_ground_truth_has_converged_below_the_errors_of_the_points():
    scene = make_scene(**SCENE)
    truth, check = convergence.ground_truth(scene, 16)
    errors = [metrics.rmse(convergence.pixel_average(scene, s), truth) for s in (1, 2, 4, 8)]
    assert check < min(errors)
    assert errors == sorted(errors, reverse=True)


def test_reference_error_decreases_with_samples(monkeypatch):
    monkeypatch.setattr(convergence, "REFERENCE_SAMPLES", (1, 2, 4, 8))
    scene = make_scene(**SCENE)
    truth, _ = convergence.ground_truth(scene, 32)
    points = convergence.reference_points(scene, truth)
    for precision in convergence.REFERENCE_PRECISIONS:
        rmse = [p["rmse"] for p in points if p["precision_or_variant"] == precision]
        assert len(rmse) == 4 and rmse == sorted(rmse, reverse=True) and rmse[-1] < rmse[0] / 4
    assert all(p["seconds"] > 0 and p["compile_seconds"] >= 0 for p in points)
    assert [p["samples_per_pixel"] for p in points[:4]] == [1, 4, 16, 64]


@pytest.mark.validation
def test_mitsuba_jittered_error_decreases_with_spp(monkeypatch):
    pytest.importorskip("mitsuba", reason="mitsuba cannot be imported")
    scene = make_scene(spheres=[{"center": [0.1, 0.0, 5.0], "radius": 1.2, "albedo": [0.9, 0.5, 0.2]}],
                       lights=[{"direction": [1, 0.5, -1]}], camera={"resolution": [16, 16]})
    truth, _ = convergence.ground_truth(scene, 32)
    monkeypatch.setattr(convergence, "MITSUBA_SPP", (1, 16, 256))
    points = convergence.mitsuba_points(scene, truth, "scalar_rgb")
    rmse = [p["rmse"] for p in points]
    assert rmse[2] < rmse[1] < rmse[0]
    assert rmse[2] < 0.01


@pytest.mark.parametrize("argv, message", [
    (["convergence", "missing.toml"], "missing.toml"),
    (["convergence", "figures/scenes/fig01_two_spheres.toml", "--resolution", "0"], "--resolution"),
    (["convergence", "figures/scenes/fig01_two_spheres.toml", "--json", "no/such/dir/out.json"], "does not exist"),
    (["bench", "--json", "no/such/dir/out.json"], "does not exist"),
])
def test_bad_input_is_one_line_and_exit_code_2(argv, message, capsys, monkeypatch):
    from raycast import cli

    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_study_without_mitsuba_writes_its_schemas_records(monkeypatch, tmp_path):
    monkeypatch.setattr(convergence, "REFERENCE_SAMPLES", (1, 2))
    monkeypatch.setattr(convergence, "GROUND_TRUTH_SAMPLES", 8)
    path = tmp_path / "scene.toml"
    path.write_text('[camera]\nresolution = [8, 6]\n[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\n'
                    '[[lights]]\ndirection = [1, 1, -1]\n')
    result = convergence.study(str(path), resolution=8, variants=())
    assert tuple(result) == convergence.SCENE.names()
    assert [tuple(p) for p in result["points"]] == [convergence.POINT.names()] * 4


def test_both_backends_are_studied_and_make_the_same_errors(monkeypatch):
    pytest.importorskip("drjit", reason="drjit is not installed (pip install '.[drjit]')")
    monkeypatch.setattr(convergence, "REFERENCE_SAMPLES", (1, 2))
    scene = make_scene(**SCENE)
    truth, _ = convergence.ground_truth(scene, 8)
    points = convergence.reference_points(scene, truth, backends=("numpy", "drjit"))
    by_label = convergence.methods(points)
    assert set(by_label) == {"reference float64", "reference float32", "reference drjit float64",
                             "reference drjit float32"}
    for precision in convergence.REFERENCE_PRECISIONS:
        numpy_rmse = [p["rmse"] for p in by_label[f"reference {precision}"]]
        drjit_rmse = [p["rmse"] for p in by_label[f"reference drjit {precision}"]]
        np.testing.assert_allclose(drjit_rmse, numpy_rmse, rtol=1e-4)
    assert "drjit" in convergence.available_backends()


def test_the_time_to_error_table_and_s_vs_2s_in_words():
    import doctest

    failed, tried = doctest.testmod(convergence)
    assert tried >= 3 and failed == 0
    points = [{"method": "a", "precision_or_variant": "x", "samples": s, "seconds": float(s), "rmse": 0.1 / s}
              for s in (1, 10, 100)]
    points += [{"method": "b", "precision_or_variant": "y", "samples": 1, "seconds": 0.5, "rmse": 0.02}]
    header, rows = convergence.equal_error_rows({"points": points})
    assert header == ["RMSE at most", "a x (s)", "b y (s)"]
    assert rows[0] == [0.02, 10.0, 0.5]  # the smallest RMSE both reach, and each one's time to it
    assert [row[0] for row in rows[1:]] == list(convergence.ERROR_TARGETS)
    assert rows[-1] == [1e-3, 100.0, None]  # b never reaches 1e-3
    words = convergence.s_vs_2s_words({"ground_truth_samples": 64, "s_vs_2s_rmse": 1e-5,
                                       "smallest_rmse_plotted": 1e-4, "ground_truth_converged": True})
    assert "S = 64" in words and "2S = 128" in words and "below the smallest error plotted" in words
