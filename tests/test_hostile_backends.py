"""The property test of hostile scene documents, on both backends: every document the NumPy backend renders, the
drjit backend renders to the agreement the README states (tests/test_drjit_render.py, ``assert_agree``).

Besides the hostile documents of tests/test_cli_hostile.py (most of which are refused), valid documents with
values anywhere in float64's range, in both precisions and both numerics.
"""

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

pytest.importorskip("drjit", reason="drjit is not installed (pip install '.[drjit]')")

from reference.errors import SceneError  # noqa: E402
from reference.scenefile import load_scene  # noqa: E402
from test_cli_hostile import _PROPERTY, RAW, toml_document  # noqa: E402
from test_drjit_render import assert_agree, both  # noqa: E402


def _agree(text: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        path.write_text(text, encoding="utf-8")
        try:
            scene = load_scene(path, ["camera.resolution=[4, 3]"])
        except SceneError:
            return  # refused, by the one loader both backends share
    with np.errstate(all="ignore"):  # the agreement's bounds of a scene at 1e300 overflow, and say so by inf
        assert_agree(scene, *both(scene))


ANY = st.one_of(st.floats(-10, 10), st.floats(-1e300, 1e300), st.sampled_from([0.0, 1e-300, -1e-300, 1e150]))
POSITIVE = st.one_of(st.floats(0.1, 10), st.floats(1e-300, 1e300))
RGB = st.lists(st.floats(0, 2), min_size=3, max_size=3)
VALID = st.builds(toml_document, st.fixed_dictionaries({
    "camera": st.fixed_dictionaries({}, optional={"specular_exponent": st.floats(0, 100),
                                                  "focal_length": POSITIVE, "position": st.lists(ANY, min_size=3,
                                                                                                  max_size=3)}),
    "render": st.fixed_dictionaries({"numerics": st.sampled_from(["report", "stable"]),
                                     "precision": st.sampled_from(["float64", "float32"])},
                                    optional={"shadows": st.booleans(), "samples": st.integers(1, 2)}),
    "spheres": st.lists(st.fixed_dictionaries({"center": st.lists(ANY, min_size=3, max_size=3), "radius": POSITIVE},
                                              optional={"specular": RGB, "ambient": RGB, "lambert": RGB}),
                        max_size=3),
    "lights": st.lists(st.one_of(st.fixed_dictionaries({"direction": st.lists(ANY, min_size=3, max_size=3)}),
                                 st.fixed_dictionaries({"position": st.lists(ANY, min_size=3, max_size=3)})),
                       max_size=2),
}))


@settings(_PROPERTY, max_examples=40, derandomize=True)
@given(RAW)
def test_any_scene_document_renders_alike_on_both_backends(text):
    _agree(text)


#: Found by the search below: a unit sphere 2.7e154 away, 8 radii from the nearest ray. Its stable
#: discriminant's terms were subnormal and the drjit backend, which flushes them to 0, saw a tangent hit.
TINY_AND_FAR = ('camera = {"specular_exponent" = 0.0, "position" = [0.0, 0.0, 0.0], '
                '"focal_length" = 4.1899399781070625e+152}\n'
                'render = {"numerics" = "stable", "precision" = "float64"}\n'
                'spheres = [{"center" = [0.0, 0.0, 2.6815615859885194e+154], "radius" = 1.0}]\nlights = []\n')


@settings(_PROPERTY, max_examples=60, derandomize=True)
@given(VALID)
@example(TINY_AND_FAR)
def test_valid_documents_of_any_range_render_alike_on_both_backends(text):
    _agree(text)


@pytest.mark.slow
@settings(_PROPERTY, max_examples=1000, derandomize=True)  # the same documents on every run: no flaky verdict
@given(st.one_of(RAW, VALID))
def test_any_scene_document_renders_alike_on_both_backends_many_more(text):
    _agree(text)


def test_the_drjit_backend_renders_values_beyond_float32_without_numpys_warnings():
    """A scene built in code (the scene file refuses it) in float32, of values beyond float32's range."""
    import warnings

    from reference import Camera, Light, RenderSettings, Scene, Sphere, render

    scene = Scene(camera=Camera(resolution=(8, 8)), render=RenderSettings(precision="float32", backend="drjit"),
                  spheres=(Sphere(center=(0, 0, 1e200), radius=1e199),),
                  lights=(Light(direction=(1, 1, -1), intensity=1e300),))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        result = render(scene)
    assert [str(w.message) for w in seen] == [] and result.image.shape == (8, 8, 3)
