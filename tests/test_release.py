"""What a release promises: a citation that validates, one version, no machine path in what is shared.

The citation file is checked against the Citation File Format 1.2.0 schema (``tests/data/cff-1.2.0.schema.json``,
as the format's authors publish it); the BibTeX of the README and the docs is generated from it
(``scripts/release.py``); and no committed or generated text holds an absolute path of this machine
(:func:`reference.shareable.scrub_paths` is the one function that keeps them out).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import reference
from raycast.cli import main as raycast
from reference.scenefile import SCENE_FORMAT, scene_to_dict
from reference.shareable import CHECKOUT, scrub_paths

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("release", ROOT / "scripts" / "release.py")
release = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(release)


# --------------------------------------------------------------------------- the citation


def test_citation_cff_validates_against_the_cff_1_2_0_schema():
    assert json.loads(release.SCHEMA.read_text())["$id"] == "https://citation-file-format.github.io/1.2.0/schema.json"
    assert release.schema_problems(release.citation()) == []


@pytest.mark.parametrize("change, message", [
    (lambda c: c.update({"repository-code": "TO-BE-FILLED-IN: the URL of the public repository"}), "repository-code"),
    (lambda c: c.update({"date-released": "20 December 2026"}), "date-released"),
    (lambda c: c.pop("authors"), "'authors' is a required property"),
    (lambda c: c["preferred-citation"].update({"type": "manuscript"}), "preferred-citation"),
])
def test_the_schema_check_rejects_what_cffconvert_rejects(change, message):
    cff = release.citation()
    change(cff)
    found = release.schema_problems(cff)
    assert found and any(message in line for line in found), found


def test_the_release_check_passes_and_prints_the_tag_and_the_one_line_on_the_url(capsys, monkeypatch):
    assert release.problems() == []
    monkeypatch.setattr(release, "git_problems", lambda version: [])  # this checkout may have changes in progress
    assert release.main([]) == 0
    out = capsys.readouterr().out.splitlines()
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert out[-1] == f"release: {version} is ready; create its tag with: git tag -a v{version} -m 'raycast-reference {version}'"
    assert sum("repository URL is left to whoever publishes" in line for line in out) == 1


def test_the_release_check_refuses_a_dirty_checkout_or_a_tag_taken(tmp_path):
    def git(*arguments):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *arguments], cwd=tmp_path, check=True,
                       capture_output=True)

    git("init", "-q")
    (tmp_path / "a").write_text("1")
    git("add", "a")
    git("commit", "-qm", "one")
    assert release.git_problems("9.9.9", tmp_path) == []
    git("tag", "v9.9.9")
    assert release.git_problems("9.9.9", tmp_path) == []  # the tag is this commit's
    (tmp_path / "a").write_text("2")
    git("commit", "-qam", "two")
    assert release.git_problems("9.9.9", tmp_path) == [
        f"git: tag v9.9.9 exists already, at {subprocess.run(['git', 'rev-parse', 'v9.9.9'], cwd=tmp_path, capture_output=True, text=True).stdout[:12]}: raise the version in pyproject.toml"]
    (tmp_path / "a").write_text("3")
    assert "git: the checkout has uncommitted changes; commit them before tagging" in release.git_problems("1.0.0", tmp_path)


def copy_of_the_release_files(tmp_path) -> Path:
    for name in ("CITATION.cff", "CHANGELOG.md", "pyproject.toml", "README.md", "docs/paper.md", "tests/data/cff-1.2.0.schema.json"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, tmp_path / name)
    return tmp_path


@pytest.mark.parametrize("name, old, new, message", [
    ("pyproject.toml", 'version = "0.1.0"', 'version = "0.1.1"', "pyproject.toml says '0.1.1'"),
    ("CHANGELOG.md", "## [0.1.0] - ", "## [0.0.9] - ", "CHANGELOG.md: the top release is 0.0.9"),
    ("CHANGELOG.md", "## What a version number promises", "## Versions", "no section 'What a version"),
    ("CITATION.cff", 'date-released: "2026-12-20"\nlicense', 'license', "date-released: missing"),
    ("CITATION.cff", "  type: software", "  type: article", "the software is the preferred citation"),
    ("README.md", "  version = {0.1.0},", "  version = {0.0.1},", "README.md: its BibTeX is not the one"),
])
def test_the_release_check_names_what_is_wrong(tmp_path, name, old, new, message):
    root = copy_of_the_release_files(tmp_path)
    text = (root / name).read_text()
    assert old in text
    (root / name).write_text(text.replace(old, new, 1))
    found = release.problems(root)
    assert any(message in line for line in found), found


def test_the_bibtex_of_the_readme_and_the_docs_is_generated_from_the_citation():
    entry = release.bibtex(release.citation())
    assert release.bibtex_blocks() == {page: [entry + "\n"] for page in release.BIBTEX_PAGES}
    assert "version = {" + release.project_version() + "}" in entry and "TO-BE-FILLED-IN" not in entry


def test_the_version_is_set_in_pyproject_toml_alone():
    version = release.project_version()
    assert metadata.version("raycast-reference") == version
    assert release.citation()["version"] == version
    run = subprocess.run([sys.executable, "-m", "raycast", "--version"], capture_output=True, text=True, timeout=120)
    assert run.stdout.strip() == f"raycast {version}"
    conf = (ROOT / "docs" / "conf.py").read_text()
    assert 'release = metadata.version("raycast-reference")' in conf and version not in conf


# --------------------------------------------------------------------------- the scene format version


def test_a_scene_states_its_format_or_gets_the_current_one(tmp_path):
    assert SCENE_FORMAT == 1
    assert reference.scene_from_dict({"scene_format": 1}) == reference.scene_from_dict({})
    assert scene_to_dict(reference.Scene())["scene_format"] == SCENE_FORMAT
    assert reference.scene_from_dict(scene_to_dict(reference.Scene())) == reference.scene_from_dict({})


@pytest.mark.parametrize("value, problem", [
    ("2", "format 2 is newer than this raycast-reference reads (1): upgrade raycast-reference to read it"),
    ("0", "must be a whole number >= 1 (this code writes 1), got 0"),
    ("true", "must be a whole number >= 1 (this code writes 1), got true"),
    ("1.0", "must be a whole number >= 1 (this code writes 1), got 1.0"),
])
def test_a_scene_format_this_code_cannot_read_is_refused_in_one_line(tmp_path, capsys, value, problem):
    scene = tmp_path / "s.toml"
    scene.write_text(f"scene_format = {value}\n[camera]\nresolution = [4, 4]\n")
    assert raycast(["render", str(scene), "-o", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"{scene}: scene_format: {problem}\n" or err.endswith(f"scene_format: {problem}\n"), err
    assert err.count("\n") == 1 and not (tmp_path / "s.png").exists()


# --------------------------------------------------------------------------- machine paths


def machine_path_pattern() -> re.Pattern:
    """An absolute path of this machine: in the checkout, its environment, the home or temporary folder,
    or any environment's ``.venv``/``site-packages`` (another checkout's, as the committed data once held)."""
    roots = {str(ROOT), str(ROOT.parent), sys.prefix, os.path.realpath(sys.prefix), os.path.expanduser("~")}
    roots = sorted((r for r in roots if r not in ("", "/")), key=len, reverse=True)
    temporary = re.escape(tempfile.gettempdir()) + r"/(?:tmp\w{8}|pytest-of-)"
    anywhere = r"(?<![\w.<])/(?:[\w.-]+/)+(?:\.venv|site-packages)/"
    return re.compile("|".join([*(re.escape(r) + r"(?![\w.-])" for r in roots), temporary, anywhere]))


def shared_text_files() -> list[Path]:
    """Every committed text file, and every generated one that is meant to be shared (paper, figures, docs site)."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    files = {ROOT / name for name in listed.decode().split("\0") if name}
    for folder in ("paper/generated", "figures/out", "docs/_build/html", "docs/generated"):
        files |= set((ROOT / folder).rglob("*")) if (ROOT / folder).is_dir() else set()
    texts = []
    for path in sorted(files):
        if path.is_file() and not path.is_symlink() and b"\0" not in path.read_bytes()[:8192]:
            texts.append(path)
    return texts


def test_no_committed_or_generated_text_holds_a_path_of_this_machine():
    pattern = machine_path_pattern()
    found = []
    for path in shared_text_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        found += [f"{path.relative_to(ROOT)}: {match.group(0)}" for match in pattern.finditer(text)]
    assert len(shared_text_files()) > 100
    assert not found, f"{len(found)} machine paths, the first: {found[:5]}"


def test_the_machine_path_pattern_finds_what_it_is_for():
    pattern = machine_path_pattern()
    for text in (f"{sys.prefix}/lib/libLLVM.so.23.1", f"{ROOT}/figures/scenes", "/srv/other-checkout/" + ".venv/lib/x.so",
                 f"{tempfile.gettempdir()}/tmpab12cd34/fit.toml", "/opt/venvs/" + "site-packages/drjit"):
        assert pattern.search(text), text
    for text in ("/usr/lib/libLLVM-15.so", "<environment>/lib/libLLVM.so.23.1", "/dev/stdout", "figures/out"):
        assert not pattern.search(text), text


def test_the_writers_scrub_machine_paths(tmp_path):
    from validation.records import write_json, write_text

    record = {"libllvm": {"path": f"{sys.prefix}/lib/libLLVM.so.23.1"}, "scene": str(CHECKOUT / "figures" / "x.toml"),
              "out": f"{tempfile.gettempdir()}/tmpab12cd34/out.png", "home": os.path.expanduser("~/scenes/a.toml")}
    write_json(tmp_path / "r.json", record)
    write_text(tmp_path / "r.md", f"libLLVM at {record['libllvm']['path']}.\n")
    written = json.loads((tmp_path / "r.json").read_text())
    assert written == {"libllvm": {"path": "<environment>/lib/libLLVM.so.23.1"}, "scene": "<checkout>/figures/x.toml",
                       "out": "<tmp>/tmpab12cd34/out.png", "home": "~/scenes/a.toml"}
    assert (tmp_path / "r.md").read_text() == "libLLVM at <environment>/lib/libLLVM.so.23.1.\n"
    assert not machine_path_pattern().search((tmp_path / "r.json").read_text())


def test_scrubbing_replaces_whole_path_components_only():
    prefix = str(CHECKOUT)
    # ``<prefix>x`` is not the checkout; it may lie under another prefix (a clone in the temporary folder)
    first, second = scrub_paths(f"{prefix}x/y {prefix}/y").split(" ")
    assert second == "<checkout>/y" and "<checkout>" not in first and first.endswith(f"{CHECKOUT.name}x/y")
    assert scrub_paths(("a", [f"'{prefix}'"], 3, None)) == ("a", ["'<checkout>'"], 3, None)
