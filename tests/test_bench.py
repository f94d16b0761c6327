"""The benchmark's pieces: its scenes, its timing harness, its memory probe and its verdicts (no timings)."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import reference
from validation import bench, measure
from validation.many_spheres import sphere_field


@pytest.mark.parametrize("count", [1, 10, 100, 1000])
def test_sphere_field_covers_the_same_area_at_every_count(count):
    scene = sphere_field(count, covered=0.2, resolution=192)
    ids = reference.render(scene, outputs=("sphere",)).sphere
    assert len(scene.spheres) == count
    assert set(np.unique(ids)) == set(range(-1, count))  # every sphere is seen
    assert (ids >= 0).mean() == pytest.approx(0.2, rel=0.12)


def test_sphere_field_refuses_spheres_that_do_not_fit():
    with pytest.raises(ValueError):
        sphere_field(2, covered=0.9)


def test_many_spheres_scene_file_is_the_generated_scene():
    loaded = reference.load_scene(Path(bench.ROOT) / "validation/bench_scenes/many_spheres.toml")
    assert replace(loaded, source="") == replace(sphere_field(100, covered=0.3, resolution=256), source="")


def test_lights_around_are_distinct_unit_vectors_toward_the_camera_side():
    lights = bench.lights_around(16)
    directions = np.array([light.direction for light in lights])
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-15)
    assert len({tuple(np.round(d, 12)) for d in directions}) == 16
    assert (directions[:, 2] < 0).all()


def test_rays_and_resolution():
    scene = bench.with_resolution(sphere_field(1), 300, 200)
    assert scene.camera.resolution == (300, 200)
    assert bench.rays(replace(scene, render=replace(scene.render, samples=3))) == 300 * 200 * 9


def test_time_call_takes_the_median_after_the_warm_up(monkeypatch):
    clock = iter([0.0, 5.5, 10.0, 11.0, 20.0, 23.0, 30.0, 32.0])  # calls of 5.5 s, then 1, 3, 2 s
    monkeypatch.setattr(measure.time, "perf_counter", lambda: next(clock))
    monkeypatch.setattr(measure, "LONG_CALL", 10.0)
    measured, result = measure.time_call(lambda: "done")
    assert (measured.first, measured.seconds, measured.repeats, measured.compile_seconds) == (5.5, 2.0, 3, 0.0)
    assert result == "done"


def test_time_call_times_a_long_call_once(monkeypatch):
    clock = iter([0.0, 7.0])
    monkeypatch.setattr(measure.time, "perf_counter", lambda: next(clock))
    measured, _ = measure.time_call(lambda: None)
    assert (measured.first, measured.seconds, measured.repeats) == (7.0, 7.0, 0)


@pytest.mark.validation
def test_time_call_reports_the_llvm_compile_of_the_first_call_only():
    mi = pytest.importorskip("mitsuba", reason="mitsuba cannot be imported")
    from validation.mitsuba.variant import probe

    works, why, _ = probe("llvm_ad_rgb")
    if not works:
        pytest.skip(f"llvm_ad_rgb does not run here: {why}")
    import drjit as dr

    mi.set_variant("llvm_ad_rgb")
    salt = float(np.random.default_rng().integers(1 << 20))  # a kernel no cache holds
    measured, value = measure.time_call(lambda: dr.sum(dr.arange(mi.Float, 1000) * salt)[0], variant="llvm_ad_rgb")
    assert value == pytest.approx(salt * 999 * 1000 / 2)
    assert measured.repeats == 3 and measured.compile_seconds > 0


def test_machine_names_cpu_cores_and_versions():
    info = measure.machine()
    assert info["cores"] >= 1 and info["cpu"] and info["numpy"] == np.__version__
    assert str(info["cores"]) in measure.describe(info)


def test_peak_memory_grows_with_the_image():
    small = bench.peak_memory(bench.fig1_path(), ["camera.resolution=[32, 32]"])
    large = bench.peak_memory(bench.fig1_path(), ["camera.resolution=[1024, 1024]"])
    image = 1024 * 1024 * 3 * 8
    assert 0 < small["before"] <= small["peak"]
    assert large["arrays"] >= image > small["arrays"]
    assert large["peak"] - small["peak"] >= image * 0.9


def test_targets_pass_and_fall_short_by_their_rule():
    rows = [("reference", "numpy float64", "report", [1.0, 1.0, 2.0]),
            ("reference", "numpy float32", "report", [0.5, 0.5, 1.0]),
            ("reference", "drjit float64", "report", [0.2, 0.1, 0.5]),
            ("limit", "fused float64", "report", [0.1, 0.1, 0.25]),
            ("reference", "drjit float32", "report", [0.4, 0.2, 1.0]),
            ("limit", "fused float32", "report", [0.4, 0.2, 1.0]),
            ("mitsuba", "llvm_ad_rgb", "all_lights", [0.4, 0.2, 2.0]),
            ("mitsuba", "llvm_ad_rgb", "direct", [0.1, 0.1, 0.1]),
            ("mitsuba", "scalar_rgb", "direct", [2.5, 3.0, 1.0]),
            ("raycast render", "numpy float64", "report", [9.0, 9.0, 9.0]),
            ("reference", "drjit float32", "report_no_shadows", [0.2, 0.2, 0.5])]
    throughput = [{"scene": "fig1", "renderer": renderer, "variant": variant, "integrator": integrator,
                   "device": "drjit llvm" if variant.startswith(("drjit", "fused")) else "numpy",
                   "round_seconds": seconds, "kernel_seconds": seconds[0] / 2}
                  for renderer, variant, integrator, seconds in rows]
    # a drjit row on a CUDA device has no target and does not replace the CPU row's
    throughput.append({**throughput[4], "device": "drjit cuda", "round_seconds": [1e-6] * 3})
    # the many-spheres scene: only its drjit float32 row and Mitsuba's, so only that target of its own
    throughput += [{**row, "scene": "many_spheres", "round_seconds": [s / 4 for s in row["round_seconds"]]}
                   for row in throughput[:10] if row["variant"] in ("drjit float32", "llvm_ad_rgb")
                   and row["integrator"] != "direct"]
    resolution = [{"resolution": 4096, "peak_memory_bytes": 0.5 * bench.GIB}]

    def point(count, variant, seconds, over=None, device="drjit llvm"):
        return {"spheres": count, "lights": count, "variant": variant, "device": device, "seconds": seconds,
                "kernel_seconds": seconds / 2 if count < 100_000 else seconds / 6,
                "speedup_over_mitsuba_direct": over, "peak_memory_bytes": seconds}

    numpy_spheres = [{"spheres": 10, "seconds": 1.0, "first_call_seconds": 1.0},
                     {"spheres": 1000, "seconds": 3.5, "first_call_seconds": 3.0}]
    spheres = [point(1000, "numpy float64", 30.0, device="numpy"), point(1000, "drjit float32", 0.1), point(100_000, "drjit float32", 0.9),
               point(1_000_000, "drjit float32", 2.4),
               point(100_000, "drjit float32", 0.01, device="drjit cuda"), point(20_000, "drjit float32", 0.5, 12.0)]
    lights = [point(2000, "numpy float64", 1.0, device="numpy"), point(2000, "drjit float64", 12.0),
              point(1, "drjit float64", 11.5)]
    clusters = [{"field": field, "spheres": 10_000, "variant": "drjit float32", "device": "drjit llvm",
                 "seconds": seconds, "kernel_seconds": seconds / 2, "covered_fraction": 0.2}
                for field, seconds in (("spread", 1.0), ("clustered", 1.5), ("deep", 2.5))]
    million = [{"spheres": 1_000_000, "peak_memory_bytes": 0.75 * bench.GIB}]
    found = bench.targets(throughput, resolution, spheres, lights, numpy_spheres, clusters, million)
    verdicts = {t["name"]: (t["value"], t["status"]) for t in found}
    notes = {t["name"]: t["note"] for t in found}
    # beside a drjit target, the limit row's ratio in the same rounds: all_lights over fused 4, 2, 8 (median 4)
    assert notes["fig1_1024_drjit_float64_over_llvm_ad_rgb_all_lights"] == (
        "the limit row reaches 4; the drjit backend takes 2 times its time")
    assert notes["many_spheres_1024_drjit_float32_over_llvm_ad_rgb_all_lights"].startswith("no limit row on this scene")
    assert notes["fig1_1024_drjit_float64_time_over_limit"].startswith("round by round from 1 to 2")  # of 2, 1, 2
    # beside the shadows' ratio, the kernels' own (0.4 / 2 against 0.2 / 2) and the host's share
    assert notes["fig1_1024_drjit_float32_shadows_on_over_off"] == (
        "round by round from 1 to 2; kernels 0.2 s against shadows off's 0.1 s (2 times), host work 0.2 s of this "
        "row's 0.4 s")
    assert notes["drjit_float32_1000000_spheres_seconds"].endswith("peak resident set of a fresh process 0.75 GiB")
    assert notes["time_1000_spheres_over_10"] == ("3.5 s against 1 s, one timed render each; their first calls, 3 s "
                                                  "and 1 s, give 3 times")
    # beside the sphere-count ratio, the kernels' own: 0.15 s over 0.05 s; the host's 0.9 - 0.15 s
    assert notes["drjit_float32_time_100000_spheres_over_1000"].startswith(
        "the kernels' execution grows 3 times (0.05 s to 0.15 s); of the 0.9 s at 100,000 spheres, 0.75 s is host")
    expected = {
        "fig1_1024_equal_work_float64_over_llvm_ad_rgb_all_lights": (0.4, "short"),  # median of 0.4, 0.2, 1
        "fig1_1024_equal_work_float32_over_llvm_ad_rgb_all_lights": (0.8, "pass"),  # of 0.8, 0.4, 2
        "fig1_1024_reference_over_scalar_rgb_direct": (2.5, "pass"),  # of 2.5, 3, 0.5
        "fig1_1024_drjit_float64_over_llvm_ad_rgb_all_lights": (2.0, "short"),  # of 2, 2, 4; 3 required
        "fig1_1024_drjit_float32_over_llvm_ad_rgb_all_lights": (1.0, "short"),  # of 1, 1, 2
        "many_spheres_1024_drjit_float32_over_llvm_ad_rgb_all_lights": (1.0, "short"),  # the same ratios
        "fig1_1024_drjit_float64_over_llvm_ad_rgb_direct": (0.5, "short"),  # of 0.5, 1, 0.2
        "fig1_1024_drjit_float32_over_llvm_ad_rgb_direct": (0.25, "short"),  # of 0.25, 0.5, 0.1
        "fig1_1024_drjit_float64_time_over_limit": (2.0, "short"),  # of 2, 1, 2
        "fig1_1024_drjit_float32_time_over_limit": (1.0, "pass"),
        "peak_memory_gib_4096": (0.5, "pass"),
        "time_1000_spheres_over_10": (3.5, "short"),  # the NumPy backend's own series
        "drjit_float32_time_100000_spheres_over_1000": (9.0, "short"),  # the CPU rows, not cuda's; 5 required
        "fig1_1024_drjit_float32_shadows_on_over_off": (2.0, "short"),  # of 2, 1, 2; 1.3 required
        "drjit_float32_1000000_spheres_seconds": (2.4, "pass"),  # under 3 s
        "drjit_float32_clustered_10000_over_spread": (1.5, "pass"), "drjit_float32_deep_10000_over_spread": (2.5, "short"),
        "drjit_float32_20000_spheres_over_llvm_ad_rgb_direct": (12.0, "pass"),
        "drjit_float64_2000_lights_time_over_numpy": (12.0, "short"),
        "drjit_float64_peak_memory_2000_lights_over_1": (12.0 / 11.5, "pass"),
    }
    assert {name: status for name, (_, status) in verdicts.items()} == {n: s for n, (_, s) in expected.items()}
    assert {name: value for name, (value, _) in verdicts.items()} == pytest.approx({n: v for n, (v, _) in expected.items()})


def test_series_targets_are_skipped_where_their_points_were_not_measured():
    resolution = [{"resolution": 4096, "peak_memory_bytes": 2.0 * bench.GIB}]
    assert [t["name"] for t in bench.targets([], resolution, [], [])] == ["peak_memory_gib_4096"]


def test_series_caps_leave_out_the_costly_points():
    at = {count: [(r.renderer, r.variant, r.integrator) for r in bench._capped(bench.SERIES_RENDERERS,
                                                                             ("llvm_ad_rgb", bench.DRJIT), count)]
          for count in (100, 1000, 20_000, 100_000)}
    assert ("reference", "numpy float64", "report") in at[100] and ("mitsuba", "llvm_ad_rgb", "direct") in at[20_000]
    assert ("reference", "numpy float64", "report") not in at[1000]
    assert at[100_000] == [("reference", "drjit float32", "report")]  # no cuda here, no NumPy, no Mitsuba
    assert bench._capped(bench.SERIES_RENDERERS, (), 10) == [bench.SERIES_RENDERERS[0]]
    lights = bench._capped(bench.LIGHT_RENDERERS, (bench.DRJIT,), max(bench.LIGHT_COUNTS), bench.LIGHT_CAPS)
    assert [r.variant for r in lights] == ["numpy float64", "drjit float64", "drjit float32"]  # NumPy at 2000 too


def test_series_points_take_mitsubas_ratio_round_by_round(monkeypatch):
    """Scripted seconds: ours 1, 2, 1 s; Mitsuba direct 2, 2, 4 s: ratios 2, 1, 4 (median 2)."""
    script = iter([(9.0, 0.5, 0, 0.0, None), (9.0, 0.0, 0, 0.0, None)]
                  + [(s, 0.0, 0, s / 4, None) for s in (1.0, 2.0, 2.0, 2.0, 1.0, 4.0)])
    monkeypatch.setattr(bench, "_once", lambda call, clock: next(script))
    rows = [bench.Renderer("reference", "numpy float64", "report", True, lambda scene: (None, None), None),
            bench.Renderer("mitsuba", "llvm_ad_rgb", "direct", False, lambda scene: (None, None), None,
                           output=lambda result: (None, "llvm"))]
    ours, theirs = bench.series_points(None, rows, rounds=3)
    assert ours["speedup_over_mitsuba_direct"] == 2.0 and ours["speedup_over_mitsuba_direct_spread"] == [1.0, 4.0]
    assert (ours["seconds"], ours["seconds_spread"], ours["compile_seconds"]) == (1.0, [1.0, 2.0], 0.5)
    assert (ours["kernel_seconds"], theirs["kernel_seconds"]) == (0.25, 0.5)  # the kernels' medians of the rounds
    assert theirs["speedup_over_mitsuba_direct"] == 1.0 and theirs["device"] == "llvm"


def test_a_second_process_finds_the_kernels_in_dr_jits_on_disk_cache(tmp_path):
    """raycast render with the drjit backend in two fresh processes with one new HOME: the first compiles
    (nothing cached), the second finds every kernel in ~/.drjit and compiles almost nothing."""
    pytest.importorskip("drjit")
    if bench.DRJIT not in bench.drjit_devices():
        pytest.skip("Dr.Jit's LLVM backend does not run here")
    overrides = ["render.shadows=true", "render.backend=drjit", f"camera.field_of_view={1 + rng_salt()}"]
    cold = bench.run_command(bench.fig1_path(), ".png", 16, overrides, str(tmp_path))
    warm = bench.run_command(bench.fig1_path(), ".png", 16, overrides, str(tmp_path))
    assert cold["kernels"] == warm["kernels"] > 0
    assert cold["cache_hits"] == 0 and warm["cache_hits"] == warm["kernels"]
    assert warm["compile"] < cold["compile"] / 10
    assert (tmp_path / ".drjit").is_dir()


def rng_salt() -> float:
    """A value no earlier run has used, so that no cache elsewhere holds the kernel (the HOME is new anyway)."""
    return float(np.random.default_rng().integers(1, 1000)) / 1e4


def test_interleaved_rounds_call_each_renderer_in_turn():
    order = []
    calls = [(lambda name=name: order.append(name), None) for name in "ABC"]
    seconds = bench.interleaved(calls, 3)
    assert order == list("ABC" * 3) and [len(s) for s in seconds] == [3, 3, 3]


def test_throughput_ratios_are_taken_round_by_round(monkeypatch):
    """Scripted seconds: the reference 1, 2, 1 s; the other row 2, 2, 4 s: speed-ups 2, 1, 4 (median 2)."""
    script = iter([(s, c, 0, 0.0, None) for s, c in
                   [(9.0, 0.0), (9.0, 0.5), (1.0, 0.0), (2.0, 0.0), (2.0, 0.0), (2.0, 0.0), (1.0, 0.0), (4.0, 0.0)]])
    monkeypatch.setattr(bench, "_once", lambda call, variant: next(script))
    count = bench.RayCount(100, 50, 0, "test")
    rows = [bench.Renderer(name, name, "report", True, lambda scene: (None, None), lambda scene: count)
            for name in ("ours", "theirs")]
    first, second = bench.throughput(None, (), rows, rounds=3)
    assert second["reference_speedup"] == 2.0 and second["reference_speedup_spread"] == [1.0, 4.0]
    assert second["seconds"] == 2.0 and second["rays_per_second"] == 150 / 2.0 and second["compile_seconds"] == 0.5
    assert first["reference_speedup"] == 1.0 and first["rays_per_second"] == 150 / 1.0


def test_throughput_compares_each_image_with_mitsubas_and_the_numpy_backends(monkeypatch):
    """Scripted images: NumPy 0, drjit 0.25, Mitsuba all_lights 1; drjit is to Mitsuba 0.75 and to NumPy 0.25 away,
    and Mitsuba's seconds over each row's (4, 2, 1 s over 1, 2, 4 s) is the speed-up over Mitsuba."""
    script = iter([(1.0, 0.0, 0, 0.0, "numpy"), (1.0, 0.2, 3, 0.0, "drjit"), (1.0, 0.1, 1, 0.0, "mitsuba")]
                  + [(s, 0.0, 0, 0.0, None) for s in (1.0, 2.0, 4.0) * 3])
    monkeypatch.setattr(bench, "_once", lambda call, clock: next(script))
    images = {"numpy": np.zeros((2, 2, 3)), "drjit": np.full((2, 2, 3), 0.25), "mitsuba": np.ones((2, 2, 3))}
    count = bench.RayCount(100, 0, 0, "test")
    rows = [bench.Renderer("reference", "numpy float64", "report", True, lambda scene: (None, None), lambda scene: count,
                           precision="float64", output=lambda result: (images[result], "numpy")),
            bench.Renderer("reference", "drjit float64", "report", True, lambda scene: (None, None), lambda scene: count,
                           needs=bench.DRJIT, precision="float64", output=lambda result: (images[result], "drjit llvm")),
            bench.Renderer("mitsuba", "llvm_ad_rgb", "all_lights", True, lambda scene: (None, None), lambda scene: count,
                           needs="llvm_ad_rgb", output=lambda result: (images[result], "llvm"))]
    ours, drjit, mitsuba = bench.throughput(None, ("llvm_ad_rgb", bench.DRJIT), rows, rounds=3)
    assert drjit["max_abs_difference_to_mitsuba"] == 0.75 and drjit["max_abs_difference_to_reference"] == 0.25
    assert ours["max_abs_difference_to_mitsuba"] == 1.0 and mitsuba["max_abs_difference_to_mitsuba"] is None
    assert (ours["speedup_over_mitsuba"], drjit["speedup_over_mitsuba"], mitsuba["speedup_over_mitsuba"]) == (4.0, 2.0, 1.0)
    assert drjit["device"] == "drjit llvm" and drjit["compile_seconds"] == 0.2 and drjit["compile_cache_hits"] == 3
    script = iter([(1.0, 0.0, 0, 0.0, "numpy"), (1.0, 0.1, 1, 0.0, "mitsuba")] + [(1.0, 0.0, 0, 0.0, None)] * 2)
    assert [r["variant"] for r in bench.throughput(None, ("llvm_ad_rgb",), rows, rounds=1)] == ["numpy float64",
                                                                                              "llvm_ad_rgb"]


def test_ray_counts_follow_their_rules():
    """One sphere: a light behind the camera lights every hit (n.l > 0 on the whole visible cap, shadows
    tested there); a light behind the sphere lights none; Mitsuba's all_lights tests every hit and light."""
    scene = reference.scene_from_dict({"camera": {"resolution": [32, 32]}, "render": {"shadows": True},
                                       "spheres": [{"center": [0, 0, 5], "radius": 1}],
                                       "lights": [{"direction": [0, 0, -1]}, {"direction": [0, 0, 1]}]}, "<test>")
    hits = int((reference.render(scene, outputs=("sphere",)).sphere >= 0).sum())
    assert bench.ours_rays(scene).shadow == hits and bench.ours_rays(scene).camera == 32 * 32
    assert bench.all_lights_rays(scene).shadow == 2 * hits
    direct = bench.direct_rays(scene)
    assert (direct.shadow, direct.other, direct.total) == (hits, hits, 32 * 32 + 2 * hits)
    no_shadows = replace(scene, render=replace(scene.render, shadows=False))
    assert bench.ours_rays(no_shadows).shadow == 0


@pytest.mark.validation
def test_the_equal_work_row_renders_the_references_image():
    """Mitsuba's all_lights at pixel centres and our render of Fig 1 with shadows: the same image."""
    pytest.importorskip("mitsuba", reason="mitsuba cannot be imported")
    from validation.mitsuba.render import load_direct, render_loaded
    from validation.mitsuba.variant import choose_variant, use_variant

    use_variant(choose_variant()[0])
    scene = bench.with_resolution(reference.load_scene(bench.fig1_path()), 64)
    scene = replace(scene, render=replace(scene.render, shadows=True))
    theirs = render_loaded(load_direct(scene, 1, False, 0, integrator={"type": "all_lights"}), 0)
    ours = reference.render(scene).image
    assert np.mean(np.all(np.abs(theirs - ours) < 1e-5, axis=-1)) > 0.999


def test_throughput_and_target_rows_are_their_schemas():
    scene = bench.with_resolution(sphere_field(1), 16)
    rows = bench.throughput(scene, (), bench.RENDERERS[:2], rounds=2)
    assert [tuple(r) for r in rows] == [bench.THROUGHPUT.names()] * 2
    resolution = [{"resolution": 16, "peak_memory_bytes": 1.0}]
    spheres = [{"spheres": 10, "seconds": 1.0, "first_call_seconds": 1.0},
               {"spheres": 1000, "seconds": 2.0, "first_call_seconds": 2.0}]
    targets = bench.targets(rows, resolution, [], [], spheres)
    assert {tuple(t) for t in targets} == {bench.TARGET.names()}


def test_every_drjit_and_limit_row_renders_its_image(monkeypatch):
    """Each row of DRJIT_RENDERERS that runs here, prepared and called as the bench calls it, on Fig 1 at 16^2;
    and the light series' peak memory in a fresh process with the drjit backend."""
    devices = bench.drjit_devices()
    if bench.DRJIT not in devices:
        pytest.skip("Dr.Jit's LLVM backend does not run here")
    scene = bench.with_resolution(bench.throughput_scene("fig1"), 16)
    rows = bench.throughput(scene, devices, bench.DRJIT_RENDERERS, rounds=1)
    assert [(r["variant"], r["integrator"]) for r in rows] == [
        ("drjit float64", "report"), ("fused float64", "report"), ("drjit float32", "report"),
        ("fused float32", "report"), ("drjit float32", "report_no_shadows")]
    assert all(r["device"] == "drjit llvm" for r in rows) and rows[-1]["shadow_rays"] == 0
    assert all(0 < r["kernel_seconds"] < r["seconds"] for r in rows)  # the kernels' time beside the render's
    points = bench.light_series(reference.load_scene(bench.fig1_path()), devices, counts=(2,), rounds=1)
    assert [p["variant"] for p in points] == ["numpy float64", "drjit float64", "drjit float32"]
    assert all(p["peak_memory_bytes"] > 0 for p in points)
    monkeypatch.setattr(bench, "THROUGHPUT_RESOLUTION", 64)
    clusters = bench.cluster_series(devices, count=100, rounds=1)
    assert [row["field"] for row in clusters] == ["spread", "clustered", "deep"]
    assert clusters[1]["covered_fraction"] < 0.1 * clusters[0]["covered_fraction"]  # packed into 1% of the image
    [point] = bench.sphere_series(devices, counts=(2000,), rounds=1)  # beyond NumPy's cap: drjit alone
    assert point["variant"] == "drjit float32" and 0.1 < point["covered_fraction"] < 0.3
