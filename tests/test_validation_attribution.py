"""Who computes what: the checks' declarations build their Mitsuba scenes, and every sentence about it agrees.

The declarations are :mod:`validation.attribution`'s; the table the validation page and the paper show is generated
from them (``paper/generate.py: attribution_rows``). A sentence of the validation page (docs/validation.md) or the
paper's Validation section that says which component Mitsuba or our code computes must be one of
:data:`CLAIMS`, each checked here against the declarations over the scene files the checks run on.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from paper import generate
from reference import load_scene
from validation import attribution
from validation_fixtures import FIGURE_SCENES, chosen_variant, mi, plugin_types, require_mitsuba, small  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def rows():
    return {row["check"]: row for row in generate.attribution_rows()}


def share(rows, check: str, component: str, name: str) -> tuple[int, int]:
    """On how many of a check's scenes the part ``name`` computes ``component``, and of how many."""
    row = rows[check]
    return sum(n for part, n, _ in row[component] if part.name == name), row["scenes"]


def owners(rows, check: str, component: str) -> set[str]:
    return {part.owner for part, _, _ in rows[check][component]}


def _figures_use_phong(rows):
    figures = [load_scene(p) for p in FIGURE_SCENES]
    return all(attribution.bsdf_of(s) == attribution.PHONG for scene in figures for s in scene.spheres if scene.spheres)


def _diffuse_only_without_specular(rows):
    spheres = [s for path in generate.scene_files(generate.VALIDATION_SCENES) for s in load_scene(ROOT / path).spheres]
    return (all((attribution.bsdf_of(s) == attribution.DIFFUSE) == (not any(s.specular)) for s in spheres)
            and any(attribution.bsdf_of(s) == attribution.DIFFUSE for s in spheres) and _figures_use_phong(rows))


#: Every sentence about who computes what, by its source and opening words, and its check.
CLAIMS = {
    ("README", "Mitsuba's camera and ray/sphere intersection serve every check;"):
        lambda rows: all(owners(rows, c, k) == {attribution.MITSUBA} for c in rows for k in ("sensor", "intersection"))
        and _figures_use_phong(rows),
    ("docs", "Mitsuba's camera and ray/sphere intersection serve every check."):
        lambda rows: all(owners(rows, c, k) == {attribution.MITSUBA} for c in rows for k in ("sensor", "intersection")),
    ("docs", "Every report figure has a specular term, so every figure is shaded by our BSDF"): _figures_use_phong,
    ("docs", "Mitsuba's `diffuse` BSDF shades only the Lambert-only spheres"): _diffuse_only_without_specular,
    ("docs", "The pixel-centre comparison runs our integrator, `all_lights`, on Mitsuba's camera rays"):
        lambda rows: (share(rows, "pixel centres", "integrator", "all_lights") == (rows["pixel centres"]["scenes"],) * 2
                      and 0 < share(rows, "z-test", "integrator", "direct")[0] < rows["z-test"]["scenes"]
                      and share(rows, "z-test", "integrator", "all_lights")[0] > 0),
    ("docs", "Our code multiplies every image Mitsuba renders by the dynamic-range scale."):
        lambda rows: all(owners(rows, c, "scaling") == {attribution.OURS} for c in rows if c != "geometry")
        and owners(rows, "geometry", "scaling") == {attribution.NONE},
    ("docs", "**Shading** (`validation/shading.py`), before post steps and with each scene's own shadow"):
        lambda rows: "the scene’s own" in rows["pixel centres"]["shadows"]
        and rows["z-test"]["shadows"].count("on (") == 1,
    ("docs", "(1) at pixel centres, every light summed by our `validation/mitsuba/all_lights.py`"):
        lambda rows: share(rows, "pixel centres", "integrator", "all_lights")[0] == rows["pixel centres"]["scenes"]
        and all(dict(attribution.pixel_centres(scene).options)["shadows"] == scene.render.shadows
                for scene in (load_scene(p) for p in FIGURE_SCENES)),
    ("docs", "A sphere containing the camera (`geo_inside_sphere`) is compared in the shading check through"):
        lambda rows: all(d.integrator == attribution.ALL_LIGHTS and dict(d.options)["front_steps"] == 1
                         for d in (check(load_scene(ROOT / "validation" / "scenes" / "geo_inside_sphere.toml"))
                                   for check in (attribution.pixel_centres, attribution.ztest))),
    ("docs", "The translation: a Lambert-only sphere is Mitsuba's `diffuse`"):
        lambda rows: (attribution.POINT.owner, attribution.STRIPES.owner, attribution.PHONG.owner,
                      attribution.CONSTANT.owner, attribution.DIFFUSE.owner, attribution.AREA.owner)
        == (attribution.OURS,) * 3 + (attribution.MITSUBA,) * 3,
    ("paper", "Where our plugin computes a component, such as the specular BSDF of every report figure"):
        _figures_use_phong,
}

#: What a sentence about who computes what looks like.
ATTRIBUTION = re.compile(r"Mitsuba(?:'s|’s)? (?:own |built-in )?(?:camera|ray/sphere|intersection|emitters?|BSDF|"
                         r"`diffuse`|`direct`|integrator|texture)|does the work|only translates|"
                         r"\bour (?:code|plugin|BSDF|integrator|texture|emitter|Python)", re.IGNORECASE)
#: Words that attributed our code to Mitsuba, in any docstring of validation/.
OVERCLAIMS = ("does the work being checked", "only translates", "the integrator) is Mitsuba's",
              "integrator stay Mitsuba's", "everything around it")


def _section(text: str, start: str, end: str) -> str:
    a = text.index(start)
    return text[a:text.index(end, a + len(start))]


def sentences(text: str) -> list[str]:
    """The prose sentences of Markdown ``text``, generated regions and code blocks left out."""
    text = re.sub(r"<!-- generated:.*?<!-- end generated -->", "", text, flags=re.DOTALL)
    text = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
    text = re.sub(r"<!--.*?-->", " ", text)
    text = " ".join(text.split())
    return [s.strip() for s in re.split(r"(?<=[.;:])\s+(?=[A-Z(`*])", text) if s.strip()]


def texts() -> dict[str, str]:
    page = (ROOT / "docs" / "validation.md").read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    paper = (ROOT / "paper" / "paper.md").read_text(encoding="utf-8")
    return {"README": readme, "docs": page, "paper": _section(paper, "# Validation", "# Numerical stability")}


def test_every_sentence_about_who_computes_what_is_a_checked_claim():
    unclaimed = []
    for source, text in texts().items():
        for sentence in sentences(text):
            if ATTRIBUTION.search(sentence) and not any(s == source and sentence.startswith(words)
                                                        for s, words in CLAIMS):
                unclaimed.append(f"{source}: {sentence[:120]}")
    assert not unclaimed, "sentences about who computes what that no claim checks:\n" + "\n".join(unclaimed)


@pytest.mark.parametrize("source, words", list(CLAIMS))
def test_each_claim_holds_against_the_declarations(rows, source, words):
    assert any(s.startswith(words) for s in sentences(texts()[source])), f"{source} no longer says {words!r}"
    assert CLAIMS[source, words](rows)


def test_no_docstring_of_validation_gives_mitsuba_our_code():
    for path in sorted((ROOT / "validation").glob("*.py")):
        doc = " ".join((ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or "").split())
        for words in OVERCLAIMS:
            assert words not in doc, f"{path.name}: {words!r}"


def test_the_table_counts_the_report_figures_specular_bsdf_as_ours(rows):
    count, scenes = share(rows, "pixel centres", "bsdf", "lambert_phong")
    assert count >= len(FIGURE_SCENES) and scenes == len(generate.scene_files(generate.VALIDATION_SCENES))
    assert share(rows, "geometry", "bsdf", "lambert_phong") == (0, scenes)  # bare spheres



#: Every part a declaration can name.
PARTS = {value for value in vars(attribution).values() if isinstance(value, attribution.Part)}


@pytest.mark.validation
@pytest.mark.parametrize("check", list(attribution.CHECKS))
def test_each_checks_mitsuba_scene_holds_exactly_its_declared_parts(chosen_variant, mi, check):
    """The plugins in the scene dictionary a check builds are the parts its declaration names, no more, no less."""
    require_mitsuba()
    from validation.mitsuba.scene import to_mitsuba_dict

    names = {part.name for part in PARTS} - {attribution.CONSTANT.name}  # rgb: the weights and lights are rgb too
    for path in generate.scene_files(generate.VALIDATION_SCENES):
        scene = small(ROOT / path, 8)
        declaration = attribution.CHECKS[check](scene)
        data = to_mitsuba_dict(scene, declaration)
        declared = {p.name for parts in attribution.uses(declaration, scene).values() for p in parts
                    if p.owner != attribution.NONE and p != attribution.DYNAMIC_RANGE}
        assert plugin_types(data) & names == declared - {attribution.CONSTANT.name}, (check, path)
        textures = {(shape["bsdf"].get("albedo") or shape["bsdf"]["reflectance"])["type"]
                    for key, shape in data.items() if key.startswith("sphere_") and "bsdf" in shape}
        assert textures == {p.name for p in attribution.uses(declaration, scene)["texture"]} - {""}, (check, path)


@pytest.mark.validation
def test_the_shading_check_records_and_renders_its_declarations(chosen_variant, mi, monkeypatch):
    """check_scene builds Mitsuba's scenes from the pixel-centre and z-test declarations, and records them."""
    from validation import shading
    from validation.mitsuba import render as mitsuba_render

    built = []
    original = mitsuba_render.to_mitsuba_dict
    monkeypatch.setattr(mitsuba_render, "to_mitsuba_dict",
                        lambda scene, declaration=None, **kw: built.append(declaration) or original(scene, declaration,
                                                                                                  **kw))
    path = next(p for p in FIGURE_SCENES if p.stem.startswith("fig01"))
    scene = small(path, 16)
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=16, pilot_spp=4, our_samples=2).summary
    assert attribution.pixel_centres(scene) in built and attribution.ztest(scene) in built
    assert summary["attribution"]["pixel centres"]["integrator"] == ["ours `all_lights`"]
    assert summary["attribution"]["pixel centres"]["bsdf"] == ["ours `lambert_phong`"]
    assert summary["shadows_compared"] == ("on" if scene.render.shadows else "off")


def test_the_benchmarks_mitsuba_rows_are_the_declared_ones():
    """bench's Mitsuba rows run the integrators the bench declarations name, on the scenes the table counts."""
    from validation import bench

    rows = [r for r in bench.RENDERERS if r.renderer == "mitsuba"]
    assert {r.integrator for r in rows} == {attribution.bench(r.integrator).integrator.name for r in rows}
    assert {r.integrator: r.equal_work for r in rows} == {"all_lights": True, "direct": False}
    assert all(dict(attribution.bench("all_lights").options)["shadows"] for _ in rows)
