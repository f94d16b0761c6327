"""The paper: its text types no measured value, its generator turns the commands' JSON into what it shows.

The generator is exercised on the synthetic JSON in ``tests/data/paper/`` (made-up
numbers in the commands' layouts, not measurements); the committed outputs in
``paper/generated/`` are checked against the committed JSON they were made from.
"""

from __future__ import annotations

import doctest
import json
import re
import shutil
import tomllib
from pathlib import Path

import pytest

from paper import build, generate, records, sentences, tables
from paper.records import DataError
from test_release import release

ROOT = Path(__file__).resolve().parent.parent
PAPER_MD = ROOT / "paper" / "paper.md"
PAPER_BIB = ROOT / "paper" / "paper.bib"
FIXTURES = ROOT / "tests" / "data" / "paper"
GENERATED = ROOT / "paper" / "generated"

#: JOSS front matter fields and sections, in the order the paper must have them.
FRONT_MATTER_FIELDS = ("title", "tags", "authors", "affiliations", "date", "bibliography")
SECTIONS = ("Summary", "Statement of need", "State of the field", "Software design", "Research use",
            "Validation", "Numerical stability", "Performance", "References")
#: Names that contain digits but are no measurement.
NAMES_WITH_DIGITS = ("Mitsuba 3", "CIEDE2000", "ΔE2000")
#: The published DOIs of the works the paper must cite (from the publishers), and those without one.
DOIS = {
    "phong1975": "10.1145/360825.360839",
    "haines2019precision": "10.1007/978-1-4842-4427-2_7",
    "goldberg1991": "10.1145/103162.103163",
    "andersson2020flip": "10.1145/3406183",
    "sharma2005ciede2000": "10.1002/col.20070",
    "jakob2019spectral": "10.1111/cgf.13626",
    "jakob2022drjit": "10.1145/3528223.3530099",
    "harris2020numpy": "10.1038/s41586-020-2649-2",
    "colour_science": "10.5281/zenodo.17837391",
    "sidak1967": "10.1080/01621459.1967.10482935",
}
NO_DOI = ("raycaster_report", "lambert1760", "press2007numerical", "pharr2023pbrt", "jakob2022mitsuba3",
          "flip_evaluator")


# --------------------------------------------------------------------------- the text


def paper_body() -> str:
    return build.front_matter(PAPER_MD.read_text(encoding="utf-8"))[1]


def typed_numbers(body: str) -> list[str]:
    """The lines of ``body`` that still hold a digit once everything that may hold one is removed.

    Removed: include lines and image targets, display and inline math, citations,
    inline code that starts with a letter (identifiers such as ``float32``), and the
    names in :data:`NAMES_WITH_DIGITS`.
    """
    text = build.INCLUDE.sub("", body)
    text = re.sub(r"!\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = re.sub(r"\$\$.*?\$\$", "", text, flags=re.DOTALL)
    text = re.sub(r"\$[^$\n]+\$", "", text)
    text = re.sub(r"\[@[^\]]+\]|@[A-Za-z][\w:-]*", "", text)
    text = re.sub(r"`[A-Za-z_][^`]*`", "", text)
    for name in NAMES_WITH_DIGITS:
        text = text.replace(name, "")
    return [line.strip() for line in text.splitlines() if re.search(r"\d", line)]


def test_typed_numbers_finds_a_typed_value_and_spares_names_math_citations_and_code():
    assert typed_numbers("the error is 1.2e-7 here\n") == ["the error is 1.2e-7 here"]
    assert typed_numbers("about 3 times faster\n") == ["about 3 times faster"]
    assert typed_numbers("in `1e-7` units\n") == ["in `1e-7` units"]
    spared = ("Mitsuba 3 in `float32` with $b^2 - 4ac$ [@phong1975] and CIEDE2000\n"
              "<!-- include: generated/geometry.md -->\n![a plot](generated/stability.png)\n$$x^2$$\n")
    assert typed_numbers(spared) == []


def test_the_paper_types_no_measured_value():
    assert typed_numbers(paper_body()) == []


def test_the_paper_has_the_joss_front_matter_and_sections_in_order():
    matter, body = build.front_matter(PAPER_MD.read_text(encoding="utf-8"))
    keys = [line.split(":")[0] for line in matter.splitlines() if re.match(r"^[a-z]+:", line)]
    assert keys == list(FRONT_MATTER_FIELDS)
    assert re.search(r"^bibliography: paper\.bib$", matter, re.MULTILINE)
    headings = re.findall(r"^# (.+)$", body, re.MULTILINE)
    assert headings == list(SECTIONS)


def prose_words(body: str) -> int:
    """Words a reader reads as text: no include lines, tables, table captions or image lines."""
    lines = [line for line in build.INCLUDE.sub("", body).splitlines()
             if not line.startswith(("|", "Table:", "!["))]
    return len(" ".join(lines).split())


def test_the_papers_own_words_are_of_joss_length():
    """JOSS asks for 250 to 1000 words of prose."""
    assert 250 <= prose_words(paper_body()) <= 1000


def test_the_generated_paper_with_its_paragraphs_stays_within_1100_words():
    expanded = GENERATED / "paper.md"
    if not expanded.is_file():
        pytest.skip("paper/generated/paper.md is not generated yet; run `make paper`")
    assert 250 <= prose_words(build.front_matter(expanded.read_text(encoding="utf-8"))[1]) <= 1100


def test_every_include_is_a_file_the_generator_writes():
    written = {name for spec in generate.PARTS.values() for name in spec.files} | set(generate.code_files())
    included = build.include_paths(PAPER_MD.read_text(encoding="utf-8"))
    assert included, "the paper includes nothing"
    assert {Path(p).name for p in included} <= written


# --------------------------------------------------------------------------- the bibliography


def bib_entries() -> dict[str, str]:
    text = PAPER_BIB.read_text(encoding="utf-8")
    starts = [(m.start(), m.group(1)) for m in re.finditer(r"^@\w+\{([^,\s]+),", text, re.MULTILINE)]
    ends = [s for s, _ in starts[1:]] + [len(text)]
    return {key: text[start:end] for (start, key), end in zip(starts, ends)}


def test_every_citation_is_in_the_bibliography_and_every_entry_is_cited():
    cited = set(re.findall(r"@([A-Za-z][\w:-]*)", re.sub(r"`[^`]*`", "", paper_body())))
    assert cited == set(bib_entries())


def test_the_bibliography_gives_the_published_dois_and_invents_none():
    entries = bib_entries()
    for key, doi in DOIS.items():
        assert re.search(r"doi\s*=\s*\{" + re.escape(doi) + r"\}", entries[key]), key
    for key in NO_DOI:
        assert "doi" not in entries[key], key


def test_the_cited_mitsuba_is_the_one_that_measured_the_papers_numbers():
    measured = json.loads((GENERATED / "data" / "bench.json").read_text(encoding="utf-8"))["machine"]["mitsuba"]
    cited = re.search(r"version\s*=\s*\{([^}]*)\}", bib_entries()["jakob2022mitsuba3"]).group(1)
    assert cited == measured


def test_the_report_entry_holds_nothing_the_report_does_not_give():
    entry = bib_entries()["raycaster_report"]
    assert entry.startswith("@misc{")
    fields = set(re.findall(r"^\s+([a-z]+)\s*=", entry, re.MULTILINE))
    assert fields == {"title", "howpublished"}
    assert "Untitled" in entry and "course" not in entry.lower()


# --------------------------------------------------------------------------- the generator


@pytest.mark.parametrize("module", [tables, records, sentences])
def test_the_docstring_examples_hold(module):
    failed, tried = doctest.testmod(module)
    assert tried > 0 and failed == 0


def test_number_text_writes_three_significant_digits_and_names_what_is_not_a_number():
    assert [tables.number_text(v) for v in (1.2345e-7, 0.5, 12.345, 1234.5, 123456.0, -2.5e-12)] == \
        ["1.23e-7", "0.5", "12.3", "1,234", "1.23e5", "-2.50e-12"]
    assert [tables.number_text(v) for v in (65536, 4096, 0, 0.0, None, True, False)] == \
        ["65,536", "4096", "0", "0", "n/a", "yes", "no"]
    assert [tables.number_text(v) for v in (float("inf"), float("-inf"), float("nan"))] == ["inf", "-inf", "NaN"]
    assert tables.percent_text(0.99871) == "99.87 %"


def test_markdown_table_aligns_numbers_right_and_escapes_pipes():
    text = tables.markdown_table(("Name", "Value"), [("a|b", 1.5), ("c", None)], "A caption.")
    lines = text.splitlines()
    assert lines[0] == "| Name | Value |"
    assert lines[1] == "|:--|--:|"
    assert lines[2] == "| a\\|b | 1.5 |"
    assert lines[3] == "| c | n/a |"
    assert lines[-1] == "Table: A caption."
    with pytest.raises(ValueError):
        tables.markdown_table(("a", "b"), [(1,)], "x")


def test_equal_error_is_the_fastest_point_reaching_the_error_every_method_reaches():
    points = [
        {"method": "a", "precision_or_variant": "x", "samples": 1, "seconds": 1.0, "rmse": 0.4},
        {"method": "a", "precision_or_variant": "x", "samples": 2, "seconds": 2.0, "rmse": 0.1},
        {"method": "b", "precision_or_variant": "y", "samples": 1, "seconds": 0.5, "rmse": 0.3},
        {"method": "b", "precision_or_variant": "y", "samples": 4, "seconds": 3.0, "rmse": 0.2},
    ]
    target, fastest = tables.equal_error(points)
    assert target == 0.2
    assert fastest["a x"]["seconds"] == 2.0
    assert fastest["b y"]["seconds"] == 3.0


def run(tmp_path, *extra, data=FIXTURES):
    return generate.main(["--reuse", "--data", str(data), "--out", str(tmp_path / "out"), *extra])


def test_generating_from_the_fixtures_writes_every_include_and_an_expanded_paper(fixture_outputs):
    out = fixture_outputs
    for name in build.include_paths(PAPER_MD.read_text(encoding="utf-8")):
        path = out / Path(name).name
        assert path.is_file() and path.stat().st_size > 0, name
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    expanded = (out / "paper.md").read_text(encoding="utf-8")
    assert "<!-- include:" not in expanded and "](generated/" not in expanded
    assert "](convergence.png)" in expanded
    bibliography = re.search(r"^bibliography: (\S+)$", expanded, re.MULTILINE).group(1)
    assert (out / bibliography).resolve() == PAPER_BIB.resolve()
    assert (out / "geometry_summary.md").read_text(encoding="utf-8") in expanded


#: What the generated files must say about the fixtures, worked out from the fixtures by hand.
EXPECTED = [
    # cells "comparison 2 / comparison 3"; "–": comparison 2 cannot see a camera inside a sphere or the near clip
    ("geometry.md", "| `synthetic_a` | 4096 | 3 | 1 | 5 | 3 / 1 | 1 / 0 | – / 4 | – / 0 | 0 / 0 | 0 / 0 | 0 | 1.25e-7 | 0.0021 "
                    "| 3.50e-6 | 0.42 | yes |"),
    ("geometry.md", "| `synthetic_b` | 2048 | 0 | 0 | 2 | 0 / 2 | 0 / 0 | – / 0 | – / 0 | 0 / 0 | 0 / 0 | 0 |"),
    ("geometry.md", "| Image diff. | Silhouette | Tie | Camera inside sphere | Near clip | Camera on surface | Unexplained "
                    "| Beyond bound |"),
    ("geometry.md", "(`llvm_ad_rgb`)"),
    ("shading.md", "| `synthetic_b` | 1.00e-6 | 1.00e-9 | 2 (0 / 0 / 0) | 2 | 1.00e-6 | 1024 | 95.00 % (99.00 %) "
                   "| 0.85 % | no | n/a | 0.002 | 4 |"),
    ("shading.md", "| `synthetic_a` | 3.10e-6 | 2.20e-8 | 3 (1 / 2 / 0) | 0 | 2.50e-6 | 256 | 99.87 % (99.00 %) "
                   "| 0.61 % | yes |"),
    ("shading.md", "| `synthetic_d` | 0 | 0 | 0 (0 / 0 / 0) | 0 | 0 | 16 | constant, equal | exact | n/a |"),
    ("shading.md", "\nNot compared: `synthetic_c`, post-processing has no Mitsuba counterpart.\n"),
    ("shading.md", "|:--|--:|--:|:--|--:|--:|--:|:--|:--|:--|--:|--:|--:|\n"),  # no Passed column: the fixture has none
    ("geometry_summary.md", "compared on 2 scenes (6144 pixels)"),  # 4096 + 2048
    ("geometry_summary.md", "the hit mask differs at 3 pixels and the sphere at 1 pixel: 3 at a silhouette, all in "
                            "`synthetic_a`; 1 tie, all in `synthetic_a`; none unexplained."),
    # silhouettes in comparison 3: 1 in synthetic_a, 2 in synthetic_b
    ("geometry_summary.md", "In Mitsuba's own render the sphere differs at 7 pixels: 3 at a silhouette, 2 in "
                            "`synthetic_b`, the rest in 1 other scene; 4 with the camera inside a sphere, all in "
                            "`synthetic_a`; none unexplained."),
    ("geometry_summary.md", "No z, normal, ray or position error lies beyond its bound; the largest relative z error "
                            "is 1.25e-7, normal angle 0.0021° and camera-ray angle 3.50e-6°."),
    ("shading_summary.md", "z-test passes on 1 of 2 scenes (not on `synthetic_b`)"),
    ("shading_summary.md", "of 5 pixels beyond the rounding bound, 1 lie within the primary hit's bound, 2 within a "
                           "shadow segment's, 2 are unexplained, and the largest error elsewhere is 2.50e-6"),
    ("shading_summary.md", "sees a uniform scaling of 0.0085 at power 0.9,"),
    ("exceptions.md", "| the camera inside a sphere: Mitsuba sees its inside wall, the report culls it | geometry: "
                      "Mitsuba's render | `synthetic_a` | 4 |"),
    ("exceptions.md", "| shadows forced on (Mitsuba's `direct`) in a scene without shadows | shading: z-test | "
                      "`synthetic_a` | 3 |"),
    ("exceptions.md", "| two spheres at the same z | geometry: our rays | `synthetic_a` | 1 |"),
    # farther_root rejected by both commands; own_sphere_shadows changes pixels and is rejected nowhere
    ("mutants_summary.md", "Of 13 mutants, 11 are rejected by some scene, 1 equivalent, 1 blind spot: "
                           "`own_sphere_shadows`.\n"),
    ("mutants.md", "| `farther_root` | the farther root of the quadratic chosen | `synthetic_a` | `synthetic_a`, "
                   "`synthetic_b` | 2 | rejected |  |"),
    ("mutants.md", "| `strict_discriminant` | `>` for `>=` in the discriminant test (a tangent ray culled) | none | "
                   "none | 0 | equivalent | its `>` is equivalent at any finite precision"),
    # synthetic_a: farther_root rejected by both commands, the rest by shading; own_sphere_shadows changes it
    ("kill_matrix.md", "| `synthetic_a` | GS | · | S | S | S | S | S | S | S | **pass** | S | S | S |"),
    ("kill_matrix.md", "| `synthetic_d` | – | – |"),  # no mutant run on it
    ("shading_summary.md", "Tested means seeing a uniform scaling of 0.01: no scene untested.\n"),
    ("shading_summary.md", "1 constant image compared exactly (`synthetic_d`)"),
    ("shading_summary.md", "compared on 3 scenes (1 not expressible in Mitsuba: `synthetic_c`)"),
    ("shading_summary.md", "rejects the negative control on 1;"),
    # 7 wrong verdicts in report/float32 for each of the 2 cases; 12 non-finite values in one
    ("stability.md", '`numerics = "report"` gives 14 wrong hit/miss verdicts away from the silhouette band and '
                     "12 non-finite output values; its worst relative z error is inf (`far_small_sphere`, `float32`)"),
    ("stability.md", '`numerics = "stable"` gives 0 wrong hit/miss verdicts'),
    ("stability.md", "its worst relative z error is 3.00e-7 (`far_small_sphere`, `float32`)"),
    ("stability.md", "Its worst ratio of z error to the bound `|z - z*|/z* <= 4 u kappa` is 0.5, within the bound."),
    ("stability_z.md", "| `grazing` | 0.5 | 1.00e-4 | 1.20e-7 | 0 |"),
    ("stability_failures.md", "| `far_small_sphere` | 7 / 12 | 0 / 0 | 0 / 0 | 0 / 0 |"),
    # synthetic_a: 1e-6 against its smallest RMSE 0.0125 (= 0.1/8); synthetic_many: 0.5, not below
    ("convergence.md", "The study renders at 32 pixels on the longer side, where fixed costs dominate the timings. "
                       "The ground truth, our own render, uses S = 256; its RMSE between S and 2S is below the smallest plotted "
                       "RMSE on 1 of 2 scenes (at most 8.00e-5 of it), and NOT on `synthetic_many` (0.5 against 0.0125)."),
    ("convergence.md", "cpu: synthetic; cores: 2"),
    # reference float32 takes 0.006 s * S^2 to an RMSE of 0.1/S; the common error is Mitsuba's best, 0.2/sqrt(64)
    ("convergence_equal_error.md", "| `synthetic_a` | 0.025 | 0.16 | 0.096 | 0.128 |"),
    ("convergence_equal_error.md", "reference float32 reaches an RMSE of 0.025 first, in 0.096 s"),
    ("bench.md", "met 2 of its 3 targets; short: peak memory at 4096² (GiB) (1.4, required < 1)"),
    ("bench_throughput.md", "| `fig1` | mitsuba | `llvm_ad_rgb` | llvm | `all_lights` | yes | 0.3 | 0.25–0.4 | 4.00e7 "
                            "| 0.625 | 0.5–0.75 | 1 (1–1) | n/a | 2.00e-5 | n/a |"),
    ("bench_throughput.md", "| `fig1` | reference | `drjit float32` | drjit llvm | `report` | yes | 0.1 | 0.09–0.12 "
                            "| 1.25e8 | 0.2 | 0.18–0.24 | 3 (2.5–3.5) | 1.50e-5 | 6.00e-8 | 0.08 |"),
    ("bench.md", "On equal work Mitsuba takes 0.625 of the NumPy backend's time on `fig1` (from 0.5 to 0.75), over "
                 "7 interleaved rounds."),
    ("bench.md", "With its kernel cache warm, the drjit backend is 3 times as fast as Mitsuba; with it empty, its "
                 "compile alone takes 0.8 times one warm render"),
    ("bench.md", "load average 1.5 when the throughput rounds ended"),
    ("bench_targets.md", "| `fig1_1024_reference_over_scalar_rgb` | 5 | >= 2 | pass |"),
    # 1250 shadow rays of Mitsuba's all_lights against the reference's 1000; drjit's compile 0.08 over its 0.1 s
    ("bench_summary.md", "On 64 × 64 images of `fig1`, equal work means the same image, every light at each pixel "
                         "centre with shadows, not the same rays: Mitsuba's row runs our `all_lights`, which traces "
                         "25 % more shadow rays than the reference, and takes 0.625 (0.5–0.75) of the "
                         "NumPy backend's time, over 7 interleaved rounds. With a warm kernel cache the drjit backend "
                         "is 3 times as fast as Mitsuba; with an empty one its compile alone takes 0.8 times a warm "
                         "render.\n"),
    ("bench_equal_work.md", "| `fig1` | reference | `drjit float32` | `report` | 4096 | 1000 | 0 | 0.1 | 0.3 | 0.08 "
                            "| 0.18 |"),
    ("bench_equal_work.md", "| `fig1` | mitsuba | `llvm_ad_rgb` | `all_lights` | 4096 | 1250 | 0 | 0.3 | 0.9 | n/a "
                            "| n/a |"),
    ("bench.md", "(`fig1`: 1000 against 1250, 25 % more)"),
    ("bench_scaling.md", "| resolution | seconds | peak memory (MiB) |"),
    ("bench_scaling.md", "| 4096 | 2.6 | 1,434 |"),  # 1503238553.6 bytes
    ("spectral.md", "| `fig07_synthetic` | 800 | 7.5 | 15 | 16 | 10.5 | 1 / 2 | 2.5 |"),
    ("spectral.md", "| white control | 1200 | 0.05 | 0.25 | 1.5 | 96 | 3 / 3 | 3 |"),
    ("spectral.md", "(`llvm_ad_spectral`, 64 pixels on the longer side, 32 × 32 points per pixel in both)"),
    ("spectral.md", "must stay below 0.5 in mean and p95 (passed)."),
    ("spectral_summary.md", "In the spectral render Figure 7's sphere is not black: luminance up to 0.012, L* 10.5.\n"),
]


@pytest.fixture(scope="module")
def fixture_outputs(tmp_path_factory):
    """The generator's outputs from the synthetic fixtures, generated once for the module."""
    tmp_path = tmp_path_factory.mktemp("paper")
    assert run(tmp_path, "--no-html") == 0
    return tmp_path / "out"


@pytest.mark.parametrize("name, expected", EXPECTED)
def test_the_tables_and_paragraphs_state_the_fixtures_values(fixture_outputs, name, expected):
    assert expected in (fixture_outputs / name).read_text(encoding="utf-8")


def test_the_geometry_paragraph_says_where_the_bulk_of_each_cause_lies_and_what_that_scene_is_for():
    rows = generate.read_part("geometry", FIXTURES)
    rows[1]["explained"] = {"tie": 7}
    rows[1]["z_beyond_bound"], rows[0]["camera_rays_beyond_bound"] = 2, 1
    text = sentences.geometry_paragraph(rows, {"synthetic_b": "Two spheres listed twice", "synthetic_a": ""})
    assert "3 at a silhouette, all in `synthetic_a`; 8 ties, 7 in `synthetic_b` (“Two spheres listed twice”), " \
           "the rest in 1 other scene; none unexplained." in text
    assert "4 with the camera inside a sphere, all in `synthetic_a`; none" in text  # no purpose given: none shown
    assert "3 errors lie beyond their bound, in `synthetic_a`, `synthetic_b`; the largest" in text


def test_each_scene_says_what_it_is_for_in_the_comment_its_file_opens_with():
    purposes = generate.scene_purposes(generate.PARTS["geometry"].scenes)
    assert purposes["geo_overlap_ties"] == "Many overlapping spheres with near ties"
    assert purposes["geo_inside_sphere"] == "A sphere containing the camera"
    assert purposes["fig01_two_spheres"] == "Figure 1"
    assert set(purposes) >= {name for name, _ in records.per_scene(
        records.load_json(GENERATED / "data" / "geometry.json"), "geometry.json")}


def copy_fixtures(tmp_path) -> Path:
    """A copy of the fixtures in ``tmp_path/data``, free to change."""
    data = tmp_path / "data"
    shutil.copytree(FIXTURES, data)
    return data


def commands_exit(monkeypatch, code: int) -> None:
    """Make every command ``make paper`` runs exit with ``code`` without running it."""
    class Exited:
        returncode = code

    monkeypatch.setattr(generate.subprocess, "run", lambda *a, **k: Exited())


def broken_fixtures(tmp_path, part, change):
    data = copy_fixtures(tmp_path)
    path = data / f"{part}.json"
    content = json.loads(path.read_text())
    change(content)
    path.write_text(json.dumps(content))
    return data


@pytest.mark.parametrize("part, change, message", [
    ("geometry", lambda d: d[1].pop("max_rel_z_error"),
     "geometry.json: scenes[synthetic_b].max_rel_z_error: missing field"),
    ("geometry", lambda d: d[0].update(pixels="many"),
     "geometry.json: scenes[synthetic_a].pixels: must be a number, got 'many'"),
    ("geometry", lambda d: d[0]["explained"].update({"camera inside sphere": 2}),
     "geometry.json: scenes[synthetic_a].explained.camera inside sphere: not a reason of this comparison "
     "(silhouette, tie, camera on surface)"),
    ("geometry", lambda d: d[1]["image_explained"].update(silhouette=1.5),
     "geometry.json: scenes[synthetic_b].image_explained.silhouette: must be a whole number of pixels, got 1.5"),
    ("geometry", lambda d: d[1].pop("image_explained"),
     "geometry.json: scenes[synthetic_b].image_explained: missing field"),
    ("shading", lambda d: d["scenes"]["figures/scenes/synthetic_a.toml"].pop("flip_mean"),
     "shading.json: scenes[synthetic_a].flip_mean: missing field"),
    ("stability", lambda d: d["cases"][3].pop("nonfinite_outputs"),
     "stability.json: cases[3].nonfinite_outputs: missing field"),
    ("convergence", lambda d: d["scenes"][1]["points"][2].pop("rmse"),
     "convergence.json: scenes[1].points[2].rmse: missing field"),
    ("bench", lambda d: d.pop("targets"), "bench.json: targets: missing field"),
    ("bench", lambda d: d["throughput"][0].update(rays_per_second=True),
     "bench.json: throughput[0].rays_per_second: must be a number, got True"),
    ("spectral", lambda d: d["white_control"].pop("limit"), "spectral.json: white_control.limit: missing field"),
    ("spectral", lambda d: d["scenes"]["figures/scenes/fig07_synthetic.toml"]["pixel_checks"][1].pop("passed"),
     "spectral.json: scenes[fig07_synthetic].pixel_checks[1].passed: missing field"),
])
def test_a_missing_or_wrong_field_is_one_line_naming_file_and_field(tmp_path, capsys, part, change, message):
    data = broken_fixtures(tmp_path, part, change)
    assert run(tmp_path, "--no-html", data=data) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.strip().endswith(message)
    assert not (tmp_path / "out" / "geometry.md").exists(), "no output is written from broken data"


def test_every_part_gives_exactly_the_files_it_declares():
    for part, spec in generate.PARTS.items():
        rows = generate.read_part(part, FIXTURES)
        assert tuple(generate.part_files(part, rows, FIXTURES)) == spec.files
        assert tuple(generate.not_measured(part)) == spec.files
    names = [name for spec in generate.PARTS.values() for name in spec.files]
    assert len(names) == len(set(names))


def test_partial_says_not_measured_where_a_part_gave_no_results(tmp_path, capsys):
    data = copy_fixtures(tmp_path)
    (data / "shading.json").unlink()
    assert run(tmp_path, "--no-html", data=data) == 2
    assert run(tmp_path, "--no-html", "--partial", data=data) == 0
    out = tmp_path / "out"
    words = "Not measured in this run: `raycast validate shading` gave no results."
    assert (out / "shading.md").read_text() == f"*{words}*\n"
    assert (out / "shading_summary.md").read_text() == f"*{words}*\n"
    assert "1.25e-7" in (out / "geometry.md").read_text()


def test_partial_does_not_show_the_old_results_of_a_command_that_failed(tmp_path, monkeypatch, capsys):
    data = copy_fixtures(tmp_path)
    commands_exit(monkeypatch, 4)
    code = generate.main(["--reuse", "figures", "geometry", "shading", "convergence", "--partial",
                          "--data", str(data), "--out", str(tmp_path / "out"), "--no-html"])
    assert code == 0
    err = capsys.readouterr().err
    assert "failed with exit code 4; stability.json was not updated; the paper says it was not measured" in err
    assert (tmp_path / "out" / "stability.md").read_text().startswith("*Not measured in this run: `raycast stability`")
    assert (tmp_path / "out" / "bench.md").read_text().startswith("*Not measured in this run: `raycast bench`")
    assert (data / "stability.json").read_bytes() == (FIXTURES / "stability.json").read_bytes()


def test_a_missing_plot_of_a_command_is_named(tmp_path, capsys):
    data = copy_fixtures(tmp_path)
    (data / "figures" / "contact_sheet.png").unlink()
    assert run(tmp_path, "--no-html", data=data) == 2
    assert capsys.readouterr().err.strip().endswith("contact_sheet.png: missing file (run `make paper` without --reuse to create it)")
    assert not (tmp_path / "out" / "stability_sweep.png").exists()


def test_a_missing_json_file_is_named(tmp_path, capsys):
    data = copy_fixtures(tmp_path)
    (data / "bench.json").unlink()
    assert run(tmp_path, "--no-html", data=data) == 2
    assert capsys.readouterr().err.strip().endswith("bench.json: missing file (run `make paper` without --reuse to create it)")


def test_the_commands_run_on_the_scene_files_the_other_parts_ship(tmp_path):
    for name in ("figures/scenes/fig01_two.toml", "figures/scenes/fig02_one.toml", "figures/scenes/fig08_blue.toml",
                 "figures/scenes/fig09_white.toml", "validation/scenes/many_small_spheres.toml",
                 "validation/scenes/near_ties.toml"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("")
    json_path = tmp_path / "g.json"
    data = tmp_path / "data"
    assert generate.command_line("geometry", data, json_path, tmp_path) == [
        "validate", "geometry", "figures/scenes/fig01_two.toml", "figures/scenes/fig02_one.toml",
        "figures/scenes/fig08_blue.toml", "figures/scenes/fig09_white.toml",
        "validation/scenes/many_small_spheres.toml", "validation/scenes/near_ties.toml", "--json", str(json_path)]
    assert generate.command_line("convergence", data, json_path, tmp_path)[1:-2] == [
        "figures/scenes/fig01_two.toml", "figures/scenes/fig08_blue.toml", "figures/scenes/fig09_white.toml",
        "validation/scenes/many_small_spheres.toml"]
    assert generate.command_line("bench", data, json_path, tmp_path) == ["bench", "--json", str(json_path)]
    assert generate.command_line("stability", data, json_path, tmp_path) == [
        "stability", "--report", str(data / "stability"), "--json", str(json_path)]
    assert generate.command_line("figures", data, None, tmp_path) == ["figures", "--out", str(data / "figures")]
    with pytest.raises(DataError, match="no scene files"):
        generate.command_line("shading", data, json_path, tmp_path / "empty")


def test_a_failing_command_stops_the_run_and_keeps_the_old_json(tmp_path, monkeypatch, capsys):
    data = copy_fixtures(tmp_path)
    before = (data / "stability.json").read_bytes()
    commands_exit(monkeypatch, 3)
    code = generate.main(["--reuse", "figures", "geometry", "shading", "convergence", "bench",
                          "--data", str(data), "--out", str(tmp_path / "out"), "--no-html"])
    assert code == 1
    err = capsys.readouterr().err
    assert f"`raycast stability --report {data / 'stability'} --json {data / 'stability.json'}`" in err
    assert err.strip().endswith("failed with exit code 3; stability.json was not updated")
    assert (data / "stability.json").read_bytes() == before
    assert sorted(p.name for p in data.iterdir()) == sorted(p.name for p in FIXTURES.iterdir())


def geometry_exits(monkeypatch, tmp_path, data, code: int, results) -> int:
    """``make paper`` with every part reused but geometry, whose command writes ``results`` and exits ``code``."""
    class Exited:
        returncode = code

    def fake_run(command, cwd):
        Path(command[command.index("--json") + 1]).write_text(json.dumps(results))
        return Exited()

    monkeypatch.setattr(generate.subprocess, "run", fake_run)
    monkeypatch.setattr(generate, "scene_files", lambda globs, root: ["figures/scenes/synthetic_a.toml"])
    return generate.main(["--reuse", "figures", "shading", "stability", "convergence", "bench", "spectral", "campaign",
                          "--data", str(data), "--out", str(tmp_path / "out"), "--no-html"])


def test_a_command_whose_checks_fail_still_gives_the_paper_its_results(tmp_path, monkeypatch, capsys):
    data = copy_fixtures(tmp_path)
    failing = json.loads((FIXTURES / "geometry.json").read_text())
    failing[1]["unexplained_disagreements"] = 5

    assert geometry_exits(monkeypatch, tmp_path, data, 1, failing) == 0
    assert "reported failed checks (exit code 1); the paper shows them" in capsys.readouterr().err
    assert json.loads((data / "geometry.json").read_text()) == failing
    assert "none unexplained. In Mitsuba's own render" not in (tmp_path / "out" / "geometry_summary.md").read_text()
    assert "1 tie, all in `synthetic_a`; 5 pixels unexplained, in `synthetic_b`." in \
        (tmp_path / "out" / "geometry_summary.md").read_text()


def test_the_figures_run_keeps_only_the_contact_sheet_and_manifest(tmp_path, monkeypatch, capsys):
    data = copy_fixtures(tmp_path)

    class Ran:
        returncode = 0

    def fake_figures(command, cwd):
        out = Path(command[command.index("--out") + 1])
        out.mkdir(parents=True)
        for name in ("contact_sheet.png", "manifest.json", "fig01_two_spheres.png"):
            (out / name).write_bytes(name.encode())
        return Ran()

    monkeypatch.setattr(generate.subprocess, "run", fake_figures)
    assert generate.main(["--reuse", "geometry", "shading", "convergence", "stability", "bench", "spectral", "campaign",
                          "--data", str(data), "--out", str(tmp_path / "out"), "--no-html"]) == 0
    assert sorted(p.name for p in (data / "figures").iterdir()) == ["contact_sheet.png", "manifest.json"]
    assert (tmp_path / "out" / "figures.png").read_bytes() == b"contact_sheet.png"
    assert sorted(p.name for p in data.iterdir()) == sorted(p.name for p in FIXTURES.iterdir())


def test_without_pandoc_the_html_is_a_notice_not_an_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(build.shutil, "which", lambda name: None)
    html = tmp_path / "paper.html"
    assert run(tmp_path, "--html", str(html)) == 0
    assert "pandoc is not installed" in capsys.readouterr().out
    assert not html.exists()


@pytest.mark.skipif(shutil.which("pandoc") is None, reason="pandoc is not installed")
def test_pandoc_builds_a_self_contained_html_with_every_reference(tmp_path, capsys):
    html = tmp_path / "paper.html"
    assert run(tmp_path, "--html", str(html)) == 0
    assert "pandoc:" not in capsys.readouterr().out, "pandoc warned (a citation not found?)"
    text = html.read_text(encoding="utf-8")
    for doi in DOIS.values():
        assert doi in text
    assert text.count('src="data:image/png;base64,') == len(build.IMAGE.findall(PAPER_MD.read_text()))
    expanded = (tmp_path / "out" / "paper.md").read_text(encoding="utf-8")
    assert text.count("<table") == expanded.count("\nTable: ") > 0
    assert build.author_names(PAPER_MD.read_text()) == ["The raycast-reference developers"]
    assert '<p class="author">The raycast-reference developers</p>' in text


def test_the_committed_outputs_are_those_of_the_committed_json(tmp_path):
    data = GENERATED / "data"
    if not any(path.is_file() for part in generate.PARTS for path in generate.inputs(part, data)):
        pytest.skip("paper/generated/data/ holds no committed measurements yet; run `make paper`")
    assert generate.main(["--reuse", "--partial", "--data", str(data), "--out", str(tmp_path), "--no-html"]) == 0
    def text(path):  # the expanded paper names the bibliography relative to its own folder
        return build.BIBLIOGRAPHY.sub("bibliography: BIB", path.read_text(encoding="utf-8"))

    for path in sorted(tmp_path.glob("*.md")):
        committed = GENERATED / path.name
        assert committed.is_file(), f"{path.name} is not committed"
        assert text(committed) == text(path), f"{path.name} is stale: run `make paper PAPER_ARGS=--reuse`"
    for name in build.include_paths(PAPER_MD.read_text(encoding="utf-8")):
        assert (GENERATED / Path(name).name).is_file(), name


# --------------------------------------------------------------------------- CITATION.cff


def test_citation_cff_matches_the_project_and_points_at_the_paper():
    """The software is the preferred citation; the paper, in preparation, is among the references
    (the schema and the release checks: tests/test_release.py)."""
    cff = release.citation()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert cff["cff-version"] == "1.2.0"
    assert cff["title"] == project["name"]
    assert cff["version"] == project["version"]
    assert cff["license"] == project["license"] == "MIT"
    assert cff["message"] and cff["authors"] and all(a["name"] for a in cff["authors"])
    assert cff["preferred-citation"]["type"] == "software"
    (paper,) = cff["references"]
    title = re.search(r"^title: '(.*)'$", PAPER_MD.read_text(encoding="utf-8"), re.MULTILINE).group(1)
    assert paper["title"] == title.replace("''", "'")
    assert paper["type"] == "article" and paper["status"] == "in-preparation"
    assert paper["authors"] == cff["authors"]
    assert "paper/paper.md" in paper["notes"]
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License\n")


# --------------------------------------------------------------------------- the README's measured tables


def test_the_docs_show_the_generated_tables_as_make_paper_left_them():
    pages = {page: build.REGION.findall(page.read_text(encoding="utf-8")) for page in build.region_pages(ROOT)}
    assert sum(map(len, pages.values())) >= 8  # validation, stability, performance
    for page, regions in pages.items():
        for _, name, body, _ in regions:
            assert body.rstrip("\n") == (ROOT / name).read_text(encoding="utf-8").rstrip("\n"), (
                f"{page.relative_to(ROOT)}'s region for {name} is stale: run make paper PAPER_ARGS=--reuse")
    assert build.refreshed_pages(ROOT) == []


def test_refresh_regions_fills_a_region_and_names_a_missing_file(tmp_path):
    (tmp_path / "paper" / "generated").mkdir(parents=True)
    (tmp_path / "paper" / "generated" / "t.md").write_text("| a |\n")
    text = "x\n<!-- generated: paper/generated/t.md -->\nold\n<!-- end generated -->\ny\n"
    assert build.refresh_regions(text, tmp_path, "R.md") == (
        "x\n<!-- generated: paper/generated/t.md -->\n| a |\n<!-- end generated -->\ny\n")
    with pytest.raises(DataError, match="region names a file that was not generated"):
        build.refresh_regions(text.replace("t.md", "u.md"), tmp_path, "R.md")


def test_a_command_with_checks_not_tested_still_gives_the_paper_its_results(tmp_path, monkeypatch, capsys):
    """``raycast validate`` exits 3 where a scene is not tested and none failed: its JSON is the paper's."""
    from validation.runner import NOT_TESTED

    data = copy_fixtures(tmp_path)
    results = json.loads((FIXTURES / "geometry.json").read_text())

    assert geometry_exits(monkeypatch, tmp_path, data, NOT_TESTED, results) == 0
    assert "left some checks not tested (exit code 3); the paper shows them as not tested" in capsys.readouterr().err
    assert json.loads((data / "geometry.json").read_text()) == results

