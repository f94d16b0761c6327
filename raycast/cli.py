"""The ``raycast`` command: ``render``, ``figures``, ``validate``, ``convergence``, ``stability``, ``spectral``, ``bench``, ``fit``.

Every argument is checked while the command line is parsed, output paths
included, so a mistake ends before any work: one line on stderr (the
command, the argument and what was wrong) and exit code 2.

The registry of subcommands sits above every layer it runs (``reference``,
``figures``, ``validation``), so none of them knows its consumers. Each
subcommand's code is imported only when it runs, so ``raycast render`` never
imports mitsuba; importing this module imports nothing of the project, so a
Ctrl-C at any moment of start-up is one line. A user's mistake
(:class:`~reference.errors.SceneError`) ends with one line on stderr and exit
code 2, and no output file. Before any work every command plans every file it
will write (:func:`output_plan`): an output that is one of the command's inputs
(the same file, after links), or two outputs that are one file (``--json R/geometry.md``
with ``--report R``), is such a mistake. SIGTERM and SIGHUP end a command as
Ctrl-C does: one line, the temporary file of a write removed, exit code 128 +
the signal's number; running out of memory is one line too.

Every line a command writes to stdout and stderr goes through one writer
(:class:`Messages`): control characters and escape sequences (a hostile file
name's) are escaped, and a closed pipe (``raycast validate ... | grep -q pass``)
loses only what would have gone into it: the files and the exit code stay those
of the whole run.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import math
import os
import re
import shutil
import signal
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

#: subcommand -> "module:function" that runs it with the parsed arguments.
_RUNNERS = {
    "render": "raycast.cli:run_render",
    "figures": "figures.build:main",
    "validate geometry": "validation.geometry:main",
    "validate shading": "validation.shading:main",
    "convergence": "validation.convergence:main",
    "stability": "validation.stability:main",
    "spectral": "validation.spectral:main",
    "bench": "validation.bench:main",
    "fit": "raycast.fit:main",
    "campaign": "validation.campaign:main",
}

#: What ``raycast`` exits with when a signal ends it (docs/cli.md, "Exit codes"); the verdicts' and a usage error's
#: codes, 0-3, are :data:`reference.errors.EXIT_OK` and its neighbours, which the commands return.
EXIT_INTERRUPTED = 130
#: The signals that end a command as Ctrl-C does (exit code 128 + the signal's number: 143, 129).
TERMINATING = ("SIGTERM", "SIGHUP")
#: How every ``--help`` says what happens to an output that is a symbolic link.
LINKS = "An output that is a symbolic link is written through: the link stays and its target gets the new file."
#: The largest ``--spp`` of ``validate shading``: 256^2 samples per pixel.
MAX_SPP = 65536


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr, exit code 2.

    argparse prints its usage block before the error; here the line names the
    command, what was wrong, and where the usage is.
    """

    def error(self, message: str):
        from reference.errors import EXIT_USAGE

        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")

    def _parse_optional(self, arg_string):
        """A word of one dash and a name with a dot or slash (``-o -.png``, ``-./x.toml``) is a value, not an option,
        unless it starts with a short option of this parser (``-ox.png``)."""
        if (len(arg_string) > 1 and arg_string[0] == "-" and arg_string[1] != "-" and re.search(r"[./]", arg_string)
                and arg_string[:2] not in self._option_string_actions):
            return None
        return super()._parse_optional(arg_string)


def _checked(check, name: str):
    """An argparse ``type`` from ``check(text)``, which returns the value or raises :class:`SceneError`.

    argparse reports the error as a usage error: one line, exit code 2, before
    the command runs.
    """

    def convert(text: str):
        from reference.errors import SceneError

        try:
            return check(text)
        except SceneError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    convert.__name__ = name
    return convert


def _output_file(text: str):
    from reference.output import check_writable

    return check_writable(text)


def _output_folder(text: str):
    from reference.output import check_writable

    return check_writable(text, folder=True)


def _input_file(text: str) -> str:
    """``type=`` of every input file: a name, not the empty string (which would name the current folder)."""
    if not text:
        raise argparse.ArgumentTypeError('"" (an empty name names no file)')
    return text


def _field(text: str) -> str:
    """``type=`` of a field name: one spelling per field, indices without leading zeros or spaces
    (``spheres[00].radius`` is ``spheres[0].radius``), so a field named twice is seen as one.

    >>> _field(" spheres[ 01 ].center[0] ")
    'spheres[1].center[0]'
    """
    return re.sub(r"\[\s*\+?(\d+)\s*\]", lambda found: f"[{int(found.group(1))}]", text.strip())


def _memory(text: str) -> int:
    """``--max-memory``: bytes, with an optional unit K, M, G or T (powers of 1024), ``2G``, ``512M``."""
    found = re.fullmatch(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*([KMGT]?)(?:i?B)?\s*", text, re.IGNORECASE)
    if not found:
        raise argparse.ArgumentTypeError(f"must be a size such as 512M, 2G or 1073741824, got {text!r}")
    value = float(found.group(1)) * 1024 ** " KMGT".index(found.group(2).upper() or " ")
    if not 1 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"must be between 1 byte and 8 EiB, got {text!r}")
    return int(value)


def _render_output(text: str):
    from reference.output import check_output_path

    return check_output_path(text)


def _integer(text: str, lo: int, hi: int, square: bool = False) -> int:
    """``text`` as an integer in ``[lo, hi]`` (a square if ``square``), or an :class:`argparse.ArgumentTypeError`."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {value}")
    root = math.isqrt(value)
    if square and root * root != value:
        raise argparse.ArgumentTypeError(f"must be a square (1, 4, 9, 16, ...), got {value}; the nearest are "
                                         f"{root * root} and {(root + 1) ** 2}")
    return value


#: ``type=`` of every output option: a file's folder must exist and be writable, a folder be creatable.
OUTPUT_FILE = _checked(_output_file, "output file")
OUTPUT_FOLDER = _checked(_output_folder, "output folder")
RENDER_OUTPUT = _checked(_render_output, "output file")


def pixels(hi: int):
    """``type=`` of a ``--resolution``: an integer 1..``hi``."""
    return lambda text: _integer(text, 1, hi)


def _positive(text: str) -> float:
    """``text`` as a finite number > 0, or an :class:`argparse.ArgumentTypeError`."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _spp(text: str) -> int:
    return _integer(text, 1, MAX_SPP, square=True)


def _figure(text: str) -> int:
    from figures.build import FIGURE_COUNT

    try:
        return _integer(text, 1, FIGURE_COUNT)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"no Figure {text}: the report's figures are 1-{FIGURE_COUNT}") from None


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("raycast-reference")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _command(sub, name: str, summary: str, description: str):
    """A subcommand with its one-line ``summary`` (in ``raycast --help``) and its ``--help`` description."""
    if LINKS not in description:
        description = f"{description} {LINKS}"
    return sub.add_parser(name, help=summary, description=f"{summary[0].upper()}{summary[1:]}. {description}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``raycast`` and all its subcommands.

    Every output option has ``type=OUTPUT_FILE`` or ``OUTPUT_FOLDER`` (``-o``
    of render: ``RENDER_OUTPUT``), so its path is checked while the arguments
    are parsed, before any work.
    """
    from reference.scene import MAX_RESOLUTION

    parser = Parser(prog="raycast", description="A NumPy reference renderer of the report's ray caster of "
                    "spheres, cross-checked against Mitsuba 3. Exit codes: 0 ok, 1 a check failed, 2 a usage or "
                    "input error (an output that is one of the inputs included), 3 not tested (a check that could "
                    "not be run), 130 interrupted, 143 and 129 terminated (SIGTERM, SIGHUP). " + LINKS)
    parser.add_argument("--version", action="version", version=f"raycast {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    scene_help = "scene file (TOML; docs/scene.md)"

    render = _command(sub, "render", "render a scene file to PNG, EXR or NPZ",
                      "PNG: 8-bit, clipped to [0, 1]; EXR: linear float32 RGB, unclipped; NPZ: the arrays image, z, "
                      "sphere and normal, and backend: which backend ran (numpy, or with render.backend=drjit the "
                      "Dr.Jit device: drjit llvm or drjit cuda; python -c \"import numpy; print(numpy.load('OUT.npz')"
                      "['backend'])\"). Every write is atomic: a failed run leaves no file. " + LINKS)
    render.add_argument("scene", metavar="SCENE", type=_input_file, help=scene_help)
    render.add_argument("-o", "--out", required=True, type=RENDER_OUTPUT, metavar="OUT",
                        help="output file: .png, .exr or .npz (its folder must exist)")
    render.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a scene field, e.g. render.numerics=stable (repeatable)")
    render.add_argument("--encode", choices=("linear", "srgb"), default=None,
                        help="PNG only: linear (default, as the report) or srgb; an error with .exr or .npz")
    render.add_argument("--max-memory", type=_memory, default=None, metavar="SIZE",
                        help="refuse, before any work, a render whose estimated peak memory passes SIZE (512M, 2G; "
                             "default: the memory available now, reference/memory.py)")

    figures = _command(sub, "figures", "regenerate the report's Figures 1-14",
                       "Renders figures/scenes/figNN_*.toml to PNG, with a contact sheet and a manifest of SHA-256 "
                       "sums.")
    figures.add_argument("--only", type=_figure, nargs="+", metavar="N", help="figure numbers to render (default all)")
    figures.add_argument("--out", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                         help="output folder (default figures/out in the current folder, the committed set when run "
                              "from the checkout; with --resolution R, figures/out-R)")
    figures.add_argument("--resolution", type=pixels(MAX_RESOLUTION), default=None, metavar="R",
                         help="R x R pixels (default: each scene file's, 512 x 512)")
    figures.add_argument("--max-memory", type=_memory, default=None, metavar="SIZE",
                         help="refuse, before any work, figures whose estimated peak memory passes SIZE (512M, 2G; "
                              "default: the memory available now, reference/memory.py)")

    validate = _command(sub, "validate", "cross-check scenes against Mitsuba 3",
                        "Each scene is rendered by the reference and by Mitsuba 3 and compared within stated bounds; "
                        "exit code 1 if any scene fails.")
    kinds = validate.add_subparsers(dest="kind", required=True, metavar="KIND")
    for kind, text, more in (
        ("geometry", "camera rays, hits, z and normals", "Every pixel: Mitsuba's camera rays, ray_intersect and aov "
         "integrator against the reference, within the first-order rounding bound."),
        ("shading", "direct lighting", "Pixel centres within a rounding bound, and whole pixels by a per-pixel "
         "Z-test against Mitsuba's direct integrator."),
    ):
        check = _command(kinds, kind, text, more)
        check.add_argument("scenes", nargs="+", metavar="SCENE", type=_input_file, help=scene_help)
        check.add_argument("--variant", default=None, help="Mitsuba variant (default: the fastest that works)")
        check.add_argument("--report", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                           help="write a Markdown report here")
        check.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE",
                           help="write per-scene results as JSON")
        if kind == "shading":
            check.add_argument("--spp", type=_spp, default=4096, metavar="MAX",
                               help="the most Mitsuba samples per pixel the statistical check may choose from its "
                                    f"pilot's variance (a square, 1..{MAX_SPP}; default 4096)")

    convergence = _command(sub, "convergence", "error against run time, reference and Mitsuba",
                           "Each renderer's error against a high-sample ground truth as samples grow.")
    convergence.add_argument("scenes", nargs="+", metavar="SCENE", type=_input_file, help=scene_help)
    convergence.add_argument("--resolution", type=pixels(4096), default=None, metavar="R",
                             help="longer image side in pixels for the study (1..4096; default 64)")
    convergence.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                             help="override a field of every scene (after render.shadows=true), repeatable")
    convergence.add_argument("--report", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                             help="write the Markdown report and plots here")
    convergence.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE", help="write every point as JSON")

    stability = _command(sub, "stability", "numerical stability against exact arithmetic",
                         "Stiff cases rendered in both numerics and both precisions, against exact answers.")
    stability.add_argument("--report", default="out/stability", type=OUTPUT_FOLDER, metavar="DIR",
                           help="folder for the table, JSON and plot (default out/stability)")
    stability.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE",
                           help="write the JSON here instead")
    stability.add_argument("--resolution", type=pixels(4096), default=24, metavar="R",
                           help="R x R pixels per case image (1..4096; default 24)")

    spectral = _command(sub, "spectral", "the report's RGB colour model against Mitsuba's spectral rendering",
                        "Each scene rendered by the reference (RGB) and by Mitsuba's spectral variant with the same "
                        "geometry and shading, compared in CIEDE2000, with a white control.")
    spectral.add_argument("scenes", nargs="+", metavar="SCENE", type=_input_file, help=scene_help)
    spectral.add_argument("--variant", default=None,
                          help="Mitsuba spectral variant (default: llvm_ad_spectral where it works, else scalar_spectral)")
    spectral.add_argument("--resolution", type=pixels(4096), default=None, metavar="R",
                          help="longer image side in pixels (1..4096; default 64)")
    spectral.add_argument("--report", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                          help="write the Markdown report and ΔE maps here")
    spectral.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE",
                          help="write per-scene results as JSON")

    bench = _command(sub, "bench", "throughput and scaling against Mitsuba in the same run",
                     "Rays per second of the reference and Mitsuba on Fig 1, scaling with resolution, spheres and "
                     "lights, and the peak memory of raycast render itself.")
    bench.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE",
                       help="write the measurements as JSON (fields: validation/bench.py, DOCUMENT)")

    fit = _command(sub, "fit", "recover scene fields from a target image by gradient descent",
                   "Adam on the drjit backend's gradients of the mean squared error, from a start scene; its learning "
                   "rate starts at LR and decays geometrically to LR/100 at the last of N steps (LR * "
                   "0.01^(step/(N-1))). Writes the fitted scene as a complete scene file and, with --report, a loss "
                   "plot; a progress bar with the loss goes to stderr where it is a terminal.")
    fit.add_argument("target", type=_input_file, help="target image: .exr, .npz or .png, as raycast render writes it")
    fit.add_argument("--scene", required=True, metavar="START", type=_input_file, help="the start " + scene_help)
    fit.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the start scene (repeatable)")
    fit.add_argument("--free", nargs="+", required=True, metavar="FIELD", type=_field,
                     help="fields to recover, e.g. lights[0].color spheres[1].albedo, or one component of one: "
                          "spheres[0].center[0]")
    fit.add_argument("--steps", type=lambda text: _integer(text, 1, 100_000), default=200, metavar="N",
                     help="Adam steps (1..100000; default 200)")
    fit.add_argument("--lr", type=_positive, default=0.02, metavar="LR",
                     help="the first step's learning rate, in the fields' units (default 0.02)")
    fit.add_argument("--out", default="fit.toml", type=OUTPUT_FILE, metavar="FIT",
                     help="the fitted scene file (default fit.toml)")
    fit.add_argument("--report", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                     help="write the loss plot (loss.png) here")
    fit.add_argument("--encode", choices=("linear", "srgb"), default="linear",
                     help="how a PNG target is encoded (default linear, as raycast render writes it)")
    _campaign_parser(sub)
    return parser


def _campaign_parser(sub) -> None:
    """``raycast campaign``'s arguments (docs/campaign.md)."""
    campaign = _command(sub, "campaign", "every check on generated scenes, on a Dask cluster, into a database",
                        "Scenes 0..N-1 drawn from seed S (validation/campaign/generator.py), each checked in a Dask "
                        "worker; DIR/campaign.sqlite holds one row per scene and check, DIR/failures/ each failure "
                        "shrunk, DIR/report.html and report.md the counts, bounds, worst scenes and coverage. "
                        "Rerunning the same command runs only the scenes missing. Exit code 1 if a check failed "
                        "or a scene crashed its worker; 2 if the database cannot be written (full disk, locked).")
    campaign.add_argument("--scenes", dest="scene_count", required=True, type=lambda text: _integer(text, 1, 10**9),
                          metavar="N",
                          help="how many scenes (indices 0..N-1)")
    campaign.add_argument("--seed", type=lambda text: _integer(text, 0, 2**63 - 1), default=0, metavar="S",
                          help="the seed the scenes are drawn from (default 0)")
    campaign.add_argument("--out", required=True, type=OUTPUT_FOLDER, metavar="DIR",
                          help="folder of the database, failures and report (resumed if it holds a campaign)")
    campaign.add_argument("--scheduler", default=None, metavar="ADDRESS",
                          help="an existing Dask scheduler, e.g. tcp://10.0.0.1:8786 (default: a LocalCluster)")
    campaign.add_argument("--workers", type=lambda text: _integer(text, 1, 4096), default=None, metavar="K",
                          help="the LocalCluster's worker processes (default: one per core)")
    campaign.add_argument("--variant", default=None, help="Mitsuba variant (default: the fastest that works)")
    campaign.add_argument("--ztest", action="store_true", help="run validate shading's Z-test too (slow)")
    campaign.add_argument("--mutants", type=lambda text: _integer(text, 1, 10**9), default=None, metavar="M",
                          help="also run the first M scenes on each mutant of validation/mutants.py")
    campaign.add_argument("--no-shrink", action="store_true", help="do not shrink failing scenes")
    campaign.add_argument("--json", default=None, type=OUTPUT_FILE, metavar="FILE",
                          help="write the campaign's summary (DIR/summary.json) here too")
    campaign.add_argument("--recheck", default=None, type=_campaign_check, metavar="CHECK",
                          help="run no new scene: check CHECK again on every scene DIR/campaign.sqlite records "
                               "(the mutants' included), replacing its rows, failures and the report")


def _campaign_check(text: str) -> str:
    """``text`` if it names a check of ``raycast campaign`` (imported only when the option is given)."""
    from validation.campaign.checks import CHECKS, OPTIONAL_CHECKS

    names = (*CHECKS, *OPTIONAL_CHECKS)
    if text not in names:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(names)}, got {text!r}")
    return text


def run_render(args) -> int:
    """``raycast render SCENE -o OUT``: render one scene file."""
    from reference import load_scene, render, save
    from reference.errors import SceneError
    from reference.memory import check_memory
    from reference.output import check_output_path, outputs_for

    out = check_output_path(args.out)
    if args.encode is not None and out.suffix.lower() != ".png":
        raise SceneError(f"--encode {args.encode}", "", f"applies to .png only, not {out.suffix} (linear values)")
    scene = load_scene(args.scene, args.set)
    check_memory(scene, outputs_for(out), out.suffix.lower(), getattr(args, "max_memory", None))
    if out.suffix.lower() == ".npz" and scene.render.backend == "drjit":
        image = _render_npz_by_parts(scene, out, render)
    else:
        result = render(scene, outputs=outputs_for(out))
        save(result, out, args.encode or "linear")
        image = result.image
    _notice_overflow(scene, image)
    return 0


def _render_npz_by_parts(scene, out, render):
    """An NPZ of the drjit backend: its geometry rendered and written, then its image; returns the image.

    The kernel's outputs stay resident until written: all four at 4096^2 in float64 are 0.94 GiB, with Dr.Jit's
    own 0.09 GiB past the 1 GiB the command's memory may take. In two kernels at most the geometry is held.
    """
    import numpy as np

    from reference.output import write_npz_parts

    kept = []

    def parts():
        geometry = render(scene, outputs=("z", "sphere", "normal"))
        arrays = {name: getattr(geometry, name) for name in ("z", "sphere", "normal")}
        del geometry
        while arrays:
            yield arrays.popitem()
        result = render(scene, outputs=("image",))
        kept.append(result.image)
        yield "image", result.image
        yield "backend", np.array(result.backend)

    write_npz_parts(out, parts())
    return kept[0]


#: What became of the values that overflowed, by ``render.numerics``.
_OVERFLOW = {"report": "inf or NaN, as the report's formulas leave them", "stable": "saturated at its largest value"}


def _notice_overflow(scene, image) -> None:
    """One line on stderr if the image overflowed its precision (nothing otherwise)."""
    from reference.numerics import overflowed

    count = overflowed(image)
    if count:
        settings = scene.render
        print(f"notice: {scene.source}: {count} of {image.size} image values overflowed {settings.precision} "
              f"(render.numerics = \"{settings.numerics}\": {_OVERFLOW[settings.numerics]})", file=sys.stderr)


class Terminated(BaseException):
    """A termination signal (:data:`TERMINATING`) raised as an exception, so every ``finally`` runs (a partial
    output file is removed, :func:`reference.output.atomic_path`), as for ``KeyboardInterrupt``."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


@contextmanager
def _termination_raises():
    """Within the block, the :data:`TERMINATING` signals raise :class:`Terminated` (main thread only).

    A signal already ignored (``nohup`` ignores SIGHUP) or handled stays so.
    """
    previous = {}
    try:
        for name in TERMINATING:
            number = getattr(signal, name, None)
            if number is not None and signal.getsignal(number) is signal.SIG_DFL:
                previous[number] = signal.signal(number, _raise_terminated)
    except ValueError:  # not the main thread: signals stay as they are
        pass
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _interrupted(error: BaseException) -> bool:
    """Whether ``error`` is Ctrl-C, also where a C extension's import wrapped it in a ``SystemError``
    ("<built-in function __import__> returned a result with an exception set")."""
    if isinstance(error, KeyboardInterrupt):
        return True
    return isinstance(error, SystemError) and isinstance(error.__cause__ or error.__context__, KeyboardInterrupt)


class Messages:
    """stdout or stderr as every command writes to it: the one writer of every message and report line.

    Each text is escaped as :func:`reference.errors.printable` escapes a
    message (line breaks, tabs and the carriage return of a progress bar
    kept), so no file name or scene text reaches the terminal as an escape
    sequence. Where the reader has gone (``| head``, ``| grep -q``), the
    rest of the text goes to ``/dev/null``: the command runs to its end, with
    the files and the exit code it would have had.
    """

    KEEP = "\n\r\t"

    def __init__(self, stream):
        self._stream = stream
        self.gone = False

    def write(self, text: str) -> int:
        if self.gone or not text:
            return len(text)
        # Before the project is imported only this module's own words are written ("raycast: interrupted"): a
        # Ctrl-C at start-up is not made to wait for the import of reference.errors.
        errors = sys.modules.get("reference.errors")
        try:
            self._stream.write(errors.printable(text, keep=self.KEEP) if errors else text)
            self._stream.flush()
        except BrokenPipeError:
            self._reader_gone()
        return len(text)

    def flush(self) -> None:
        if not self.gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._reader_gone()

    def _reader_gone(self) -> None:
        """The pipe is closed: what is still buffered, and all that follows, goes to ``/dev/null``."""
        self.gone = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextmanager
def _one_writer():
    """Within the block, ``sys.stdout`` and ``sys.stderr`` are :class:`Messages`."""
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Messages(sys.stdout), Messages(sys.stderr)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        sys.stdout, sys.stderr = streams


def _usable(folder: str) -> bool:
    """Whether ``folder`` is a folder this process may write into, or its nearest existing parent is (nothing is
    made here)."""
    path = os.path.abspath(folder)
    while not os.path.lexists(path):
        if os.path.dirname(path) == path:
            return False
        path = os.path.dirname(path)
    return os.path.isdir(path) and os.access(path, os.W_OK | os.X_OK)


def quiet_caches(environ=os.environ) -> None:
    """Where ``HOME`` or a cache folder cannot be used, give Dr.Jit and matplotlib a temporary one.

    Dr.Jit keeps compiled kernels in ``$HOME/.drjit`` and matplotlib its
    settings and font cache in ``$MPLCONFIGDIR`` (``$XDG_CONFIG_HOME/matplotlib``,
    ``$XDG_CACHE_HOME/matplotlib``, below ``HOME`` by default). Where those are
    not writable (``HOME=/nonexistent``, a read-only home) each says so in its
    own lines on every run; with a temporary folder, removed at exit, the run
    is the same, only its kernels are compiled afresh.
    """
    home = environ.get("HOME", "")
    temporary = []

    def folder() -> str:
        if not temporary:
            temporary.append(tempfile.mkdtemp(prefix="raycast-cache-"))
            atexit.register(shutil.rmtree, temporary[0], True)
        return temporary[0]

    if not home or not _usable(os.path.join(home, ".drjit")):
        environ["HOME"] = folder()
        home = environ["HOME"]
    if "MPLCONFIGDIR" not in environ or not _usable(environ["MPLCONFIGDIR"]):
        config = environ.get("XDG_CONFIG_HOME") or os.path.join(home, ".config")
        cache = environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache")
        if "MPLCONFIGDIR" in environ or not (_usable(os.path.join(config, "matplotlib"))
                                             and _usable(os.path.join(cache, "matplotlib"))):
            environ["MPLCONFIGDIR"] = folder()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``raycast`` console script.

    Ctrl-C at any moment (start-up included) is one line and exit code 130;
    SIGTERM and SIGHUP one line and 128 + the signal's number. Every line goes
    through :class:`Messages`.
    """
    prog = ["raycast"]
    with _termination_raises(), _one_writer():
        try:
            quiet_caches()
            return _main(argv, prog)
        except Terminated as stop:
            print(f"{prog[0]}: terminated ({signal.Signals(stop.signum).name})", file=sys.stderr)
            return 128 + stop.signum
        except (KeyboardInterrupt, SystemError) as error:
            if not _interrupted(error):
                raise
            print(f"{prog[0]}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED


def command_inputs(key: str, args) -> dict:
    """The files a subcommand reads, by what a message calls them: ``{"SCENE": "a.toml", ...}``.

    ``raycast fit``'s target and start scene are among them, so its ``--out``
    is checked against both here, as every subcommand's outputs are.
    """
    inputs = {}
    for dest, name in (("scene", "SCENE" if key != "fit" else "--scene"), ("target", "TARGET")):
        if getattr(args, dest, None) is not None:
            inputs[name] = getattr(args, dest)
    for index, path in enumerate(getattr(args, "scenes", None) or ()):
        inputs[f"SCENE {path}" if index else "SCENE"] = path
    if key == "figures":
        from figures.build import SCENES

        inputs.update({f"figure scene {p.name}": p for p in sorted(SCENES.glob("*.toml"))})
    if key == "bench":
        from validation.bench import ROOT, SCENES

        inputs.update({f"bench scene {p.name}": p for pattern in SCENES.values() for p in sorted(ROOT.glob(pattern))})
    return inputs


def output_plan(key: str, args) -> dict:
    """Every path a subcommand will write, by what a message calls it, known before any work.

    A file option (``--json``, ``-o``, ``--out``) is its path; a folder
    option (``--report``, ``figures --out``) is the folder and the files the
    command writes into it, a name with ``*`` standing for the files it names
    after each scene (``R/scene_*``: ``scene_ours.png``, ...).
    :func:`reference.output.check_plan` refuses two that are one file, and
    any that is an input.
    """
    plan = {"--json": getattr(args, "json", None)}
    if key in ("render", "fit"):
        plan["-o/--out" if key == "render" else "--out"] = args.out
    report = getattr(args, "report", None) if key != "figures" else args.out
    files = []
    if key.startswith("validate "):
        from validation.runner import scene_names

        kind = key.split()[1]
        files = [f"{kind}.md", "index.md", *(f"{_glob_escape(name)}_*" for name in scene_names(args.scenes))]
    elif key == "convergence":
        stems = [Path(path).stem for path in args.scenes]
        twice = sorted({stem for stem in stems if stems.count(stem) > 1})
        if report is not None and twice:
            from reference.errors import SceneError

            raise SceneError(f"--report {report}", "", f"two scenes would write one plot, {twice[0]}.png: give "
                             "scenes of different names")
        files = ["convergence.md", *(f"{stem}.png" for stem in stems)]
    elif key == "spectral":
        from validation.runner import scene_names

        files = ["spectral.md", "spectral_summary.md", "white_control_delta_e.png",
                 *(f"{name}_delta_e.png" for name in scene_names(args.scenes))]
    elif key == "stability":
        report = report or "out/stability"
        files = ["stability.md", "stability_z_error.png", *([] if args.json else ["stability.json"])]
    elif key == "fit":
        files = ["loss.png"]
    if report is not None:
        plan[f"--report {report}" if key != "figures" else f"--out {report}"] = report
        for name in files:
            plan[f"--report {report}: {name}"] = Path(report) / name
    return {option: path for option, path in plan.items() if path is not None}


def _glob_escape(name: str) -> str:
    """``name`` with ``*``, ``?`` and ``[`` matching only themselves in :func:`fnmatch.fnmatchcase`."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def _main(argv, prog: list) -> int:
    from reference.errors import EXIT_OK, EXIT_USAGE, SceneError
    from reference.output import check_plan, protected

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or a usage error already reported in one line
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    key = args.command if args.command != "validate" else f"validate {args.kind}"
    prog[0] = f"raycast {key}"
    module, function = _RUNNERS[key].split(":")
    try:
        inputs = command_inputs(key, args)
        try:
            check_plan(output_plan(key, args), inputs)
        except SceneError as error:
            print(f"{prog[0]}: {error} (see {prog[0]} --help)", file=sys.stderr)
            return EXIT_USAGE
        if key == "figures":
            _figures_fit(args)
        with protected(inputs.values()):
            return getattr(importlib.import_module(module), function)(args) or EXIT_OK
    except SceneError as error:
        print(str(error), file=sys.stderr)
        return EXIT_USAGE
    except MemoryError as error:
        print(f"{prog[0]}: out of memory{_memory_words(error)}; a smaller resolution, fewer samples or fewer "
              "post steps need less (the estimate before a render: reference/memory.py)", file=sys.stderr)
        return EXIT_USAGE


def _figures_fit(args) -> None:
    """A :class:`~reference.errors.SceneError` before any work where a figure's render would not fit in memory
    (``--max-memory``, or the memory available): the figures are rendered one at a time, so the largest counts."""
    from figures.build import find_figures, scene_overrides, select
    from reference.memory import check_memory
    from reference.scenefile import load_scene

    for figure in select(find_figures(), args.only):
        check_memory(load_scene(figure.scene, scene_overrides(args.resolution)), ("image",), ".png",
                     getattr(args, "max_memory", None))


def _memory_words(error: MemoryError) -> str:
    """NumPy's words for a failed allocation, ``(unable to allocate 6.00 GiB ...)``, or nothing."""
    text = str(error).strip()
    return f" ({text[:1].lower()}{text[1:]})" if text else ""
