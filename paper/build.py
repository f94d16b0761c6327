"""From ``paper.md`` and its generated includes to one self-contained paper.

``paper.md`` names each generated table or paragraph on a line of its own,
``<!-- include: generated/NAME.md -->``, and each plot as an image
``![caption](generated/NAME.png)``. :func:`expand` puts the files' text in
place of the include lines, giving the Markdown a journal or pandoc reads;
:func:`build_html` runs pandoc on it when pandoc is installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from reference.output import atomic_path

from .records import DataError

#: A line that includes a generated file, and the path it names.
INCLUDE = re.compile(r"^<!-- include: (generated/[A-Za-z0-9_.\-]+) -->[ \t]*$", re.MULTILINE)
#: An image of a generated plot, and the path it names.
IMAGE = re.compile(r"(!\[[^\]]*\]\()(generated/[A-Za-z0-9_.\-]+)(\))")
#: A region of a page (the README, ``docs/*.md``) that holds a generated file's text: the opening line names the file.
REGION = re.compile(r"^(<!-- generated: (paper/generated/[A-Za-z0-9_.\-]+\.md) -->\n)(.*?)(^<!-- end generated -->)$",
                    re.MULTILINE | re.DOTALL)
#: The front matter's bibliography line.
BIBLIOGRAPHY = re.compile(r"^bibliography:[ \t]*(\S+)[ \t]*$", re.MULTILINE)


def front_matter(text: str) -> tuple[str, str]:
    """``(front matter, body)`` of a Markdown file that opens with a ``---`` YAML block."""
    match = re.match(r"---\n(.*?\n)---\n", text, re.DOTALL)
    if not match:
        return "", text
    return match.group(1), text[match.end():]


def include_paths(text: str) -> list[str]:
    """Every generated file ``text`` includes, tables and paragraphs first, then images."""
    return INCLUDE.findall(text) + [m.group(2) for m in IMAGE.finditer(text)]


def expand(text: str, generated: Path, source: str, bibliography: str) -> str:
    """``text`` with every include line replaced by the file it names, for a file inside ``generated``.

    Parameters
    ----------
    text : str
        The paper's Markdown.
    generated : Path
        The folder holding the generated files (``generated/NAME`` is ``generated / NAME``).
    source : str
        The paper's file name, for the error when an include is missing.
    bibliography : str
        The bibliography's path as seen from ``generated``, written into the front matter.
    """
    def included(match: re.Match) -> str:
        path = generated / Path(match.group(1)).name
        if not path.is_file():
            raise DataError(source, match.group(1), "included file was not generated")
        return path.read_text(encoding="utf-8").rstrip("\n")

    for name in [m.group(2) for m in IMAGE.finditer(text)]:
        if not (generated / Path(name).name).is_file():
            raise DataError(source, name, "plot was not generated")
    text = INCLUDE.sub(included, text)
    text = IMAGE.sub(lambda m: m.group(1) + Path(m.group(2)).name + m.group(3), text)
    return BIBLIOGRAPHY.sub(f"bibliography: {bibliography}", text, count=1)


def refresh_regions(text: str, root: Path, source: str) -> str:
    """``text`` with every generated region's body replaced by the file its opening line names.

    The documentation's pages show measured tables between
    ``<!-- generated: paper/generated/NAME.md -->`` and ``<!-- end generated -->``;
    ``make paper`` refreshes them from the same files the paper includes, so no
    measured value in the documentation is typed by hand.
    """
    def refreshed(match: re.Match) -> str:
        path = root / match.group(2)
        if not path.is_file():
            raise DataError(source, match.group(2), "region names a file that was not generated")
        return match.group(1) + path.read_text(encoding="utf-8").rstrip("\n") + "\n" + match.group(4)

    return REGION.sub(refreshed, text)


def region_pages(root: Path) -> list[Path]:
    """The pages that may hold generated regions: ``README.md`` and every Markdown page of ``docs/``."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def refreshed_pages(root: Path) -> list[tuple[Path, str]]:
    """``(page, its new text)`` for every page of :func:`region_pages` whose regions are stale."""
    changed = []
    for page in region_pages(root):
        text = page.read_text(encoding="utf-8")
        refreshed = refresh_regions(text, root, page.relative_to(root).as_posix())
        if refreshed != text:
            changed.append((page, refreshed))
    return changed


def author_names(text: str) -> list[str]:
    """The names in the JOSS front matter's ``authors`` list, which pandoc's HTML title block does not read."""
    matter, _ = front_matter(text)
    block = re.search(r"^authors:\n((?:[ -].*\n)*)", matter, re.MULTILINE)
    return re.findall(r"^  - name: *(.+?) *$", block.group(1), re.MULTILINE) if block else []


def pandoc() -> str | None:
    """The pandoc executable on PATH, or ``None``."""
    return shutil.which("pandoc")


def build_html(markdown: Path, html: Path) -> bool:
    """Run pandoc on the expanded ``markdown`` (in its folder) to a self-contained ``html``.

    Returns ``False``, after a one-line notice, when pandoc is not installed;
    raises :class:`DataError` with pandoc's message when pandoc fails.
    """
    executable = pandoc()
    if executable is None:
        print("paper: pandoc is not installed; the tables and plots are written, the HTML is not", flush=True)
        return False
    help_text = subprocess.run([executable, "--help"], capture_output=True, text=True).stdout
    embed = ["--embed-resources", "--standalone"] if "--embed-resources" in help_text else ["--self-contained"]
    authors = [f"--metadata=author:{name}" for name in author_names(markdown.read_text(encoding="utf-8"))]
    command = [executable, markdown.name, "--from", "markdown", "--to", "html5", "--standalone", "--citeproc",
               "--mathml", *embed, "--metadata", "link-citations=true", *authors, "-o"]
    with atomic_path(Path(html).resolve()) as tmp:
        run = subprocess.run([*command, str(tmp)], cwd=markdown.parent, capture_output=True, text=True)
        warnings = [line for line in run.stderr.splitlines() if line.strip()]
        if run.returncode != 0:
            raise DataError(str(markdown), "", f"pandoc failed: {' '.join(warnings) or f'exit code {run.returncode}'}")
    for line in warnings:
        print(f"paper: pandoc: {line}", flush=True)
    return True
