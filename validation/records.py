"""The files the commands write: text, JSON and Markdown tables, whole or not at all; the JSON's schemas.

Every write goes to a temporary file renamed into place
(:func:`reference.output.atomic_path`), so a failed run leaves no partial
file. :func:`~reference.output.check_writable` (re-exported here) checks an output path before the long work
starts, so a mistake in it ends with one line (:class:`SceneError`), not a
lost run.

Each kind of JSON record is described once, by the command that writes it, as
a :class:`Schema` beside the code that builds the record (which checks every
record against it with :meth:`Schema.check`); ``paper/`` reads its fields
from there.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from reference.output import atomic_path, check_writable  # noqa: F401 (check_writable re-exported)
from reference.shareable import scrub_paths


def write_text(path: str | Path, text: str) -> None:
    """``text`` at ``path``, UTF-8, whole or not at all (its folder is created if missing).

    A character UTF-8 cannot hold (the lone surrogate by which Python spells
    a file name's byte that is not UTF-8, ``\\udcff``) is written as that
    escape, so a report that names such a file is written in any locale.
    The text holds no absolute path of this machine (:func:`reference.shareable.scrub_paths`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_bytes(scrub_paths(text).encode("utf-8", errors="backslashreplace"))


def write_json(path: str | Path, data) -> None:
    """``data`` as indented JSON at ``path`` (``null`` where a value is not defined), whole or not at all."""
    write_text(path, json.dumps(data, indent=2) + "\n")


def markdown_table(header: list[str], rows: list[list], *, digits: int = 4, missing: str = "") -> str:
    """A Markdown table, one line per row; floats written with ``digits`` significant digits.

    Parameters
    ----------
    header : list of str
        The column titles.
    rows : list of lists
        One list of cells per row; a cell is written with ``str`` except
        floats (``digits`` significant digits) and ``None`` (``missing``).
    digits : int
        Significant digits of a float cell.
    missing : str
        The text of a ``None`` cell (a value that is not defined).

    Examples
    --------
    >>> print(markdown_table(["a", "b"], [[1, 0.123456], [None, "x"]], missing="-"))
    | a | b |
    |---|---|
    | 1 | 0.1235 |
    | - | x |
    """
    def cell(value):
        if isinstance(value, float):
            return f"{value:.{digits}g}"
        return missing if value is None else str(value)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


#: The kinds of value a :class:`Field` holds (each may also be ``null``: not measured, not defined).
NUMBER, TEXT, FLAG, LIST, OBJECT = "number", "text", "flag", "list", "object"


@dataclass(frozen=True)
class Field:
    """One field of a JSON record: its ``name``, its ``kind`` (:data:`NUMBER`, :data:`TEXT`,
    :data:`FLAG`, :data:`LIST` or :data:`OBJECT`) and what it holds (``meaning``)."""

    name: str
    kind: str
    meaning: str


@dataclass(frozen=True)
class Schema:
    """The fields of one kind of JSON record, in the order the command writes them.

    ``record`` says what one record is (``one scene of raycast validate geometry --json``).
    """

    record: str
    fields: tuple[Field, ...]

    def names(self) -> tuple[str, ...]:
        """The field names, in order."""
        return tuple(f.name for f in self.fields)

    def pick(self, *names: str) -> tuple[Field, ...]:
        """The fields named, in the order given; a :class:`KeyError` names any the schema lacks."""
        by_name = {f.name: f for f in self.fields}
        missing = [name for name in names if name not in by_name]
        if missing:
            raise KeyError(f"{self.record}: no field {', '.join(missing)}")
        return tuple(by_name[name] for name in names)

    def check(self, record: dict) -> dict:
        """``record`` itself, once its keys are exactly the schema's; else a :class:`ValueError` naming the difference.

        Commands call it on every record they write, so a field added or
        dropped without its schema fails at once.
        """
        extra = [k for k in record if k not in self.names()]
        missing = [k for k in self.names() if k not in record]
        if extra or missing:
            raise ValueError(f"{self.record}: fields not in its schema {extra}, schema fields missing {missing}")
        return record
