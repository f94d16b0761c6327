"""The ``raycast`` command: ``render``, ``figures``, ``validate``, ``convergence``, ``stability``, ``spectral``, ``bench``, ``fit``.

Every argument is checked while the command line is parsed, output paths
included, so a mistake ends before any work: one line on stderr (the
command, the argument and what was wrong) and exit code 2.

The registry of subcommands sits above every layer it runs (``reference``,
``figures``, ``validation``), so none of them knows its consumers. Each
subcommand's code is imported only when it runs, so ``raycast render`` never
imports mitsuba. A user's mistake (:class:`~reference.errors.SceneError`)
ends with one line on stderr and exit code 2, and no output file.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys

from reference.errors import SceneError
from reference.scene import MAX_RESOLUTION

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
}

#: What ``raycast`` exits with, the same for every subcommand (README, "Exit codes").
EXIT_OK, EXIT_CHECK_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The largest ``--spp`` of ``validate shading``: 256^2 samples per pixel.
MAX_SPP = 65536


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr, exit code 2.

    argparse prints its usage block before the error; here the line names the
    command, what was wrong, and where the usage is.
    """

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _checked(check, name: str):
    """An argparse ``type`` from ``check(text)``, which returns the value or raises :class:`SceneError`.

    argparse reports the error as a usage error: one line, exit code 2, before
    the command runs.
    """

    def convert(text: str):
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
    return sub.add_parser(name, help=summary, description=f"{summary[0].upper()}{summary[1:]}. {description}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``raycast`` and all its subcommands.

    Every output option has ``type=OUTPUT_FILE`` or ``OUTPUT_FOLDER`` (``-o``
    of render: ``RENDER_OUTPUT``), so its path is checked while the arguments
    are parsed, before any work.
    """
    parser = Parser(prog="raycast", description="A NumPy reference renderer of the report's ray caster of "
                    "spheres, cross-checked against Mitsuba 3. Exit codes: 0 ok, 1 a check failed, 2 a usage or "
                    "input error, 130 interrupted.")
    parser.add_argument("--version", action="version", version=f"raycast {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    scene_help = "scene file (TOML; README, 'The scene file')"

    render = _command(sub, "render", "render a scene file to PNG, EXR or NPZ",
                      "PNG: 8-bit, clipped to [0, 1]; EXR: linear float32 RGB, unclipped; NPZ: the arrays image, z, "
                      "sphere and normal, and backend: which backend ran (numpy, or with render.backend=drjit the "
                      "Dr.Jit device: drjit llvm or drjit cuda; python -c \"import numpy; print(numpy.load('OUT.npz')"
                      "['backend'])\"). Every write is atomic: a failed run leaves no file.")
    render.add_argument("scene", metavar="SCENE", help=scene_help)
    render.add_argument("-o", "--out", required=True, type=RENDER_OUTPUT, metavar="OUT",
                        help="output file: .png, .exr or .npz (its folder must exist)")
    render.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a scene field, e.g. render.numerics=stable (repeatable)")
    render.add_argument("--encode", choices=("linear", "srgb"), default=None,
                        help="PNG only: linear (default, as the report) or srgb; an error with .exr or .npz")

    figures = _command(sub, "figures", "regenerate the report's Figures 1-14",
                       "Renders figures/scenes/figNN_*.toml to PNG, with a contact sheet and a manifest of SHA-256 "
                       "sums.")
    figures.add_argument("--only", type=_figure, nargs="+", metavar="N", help="figure numbers to render (default all)")
    figures.add_argument("--out", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                         help="output folder (default figures/out, the committed set; with --resolution R, "
                              "figures/out-R)")
    figures.add_argument("--resolution", type=pixels(MAX_RESOLUTION), default=None, metavar="R",
                         help="R x R pixels (default: each scene file's, 512 x 512)")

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
        check.add_argument("scenes", nargs="+", metavar="SCENE", help=scene_help)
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
    convergence.add_argument("scenes", nargs="+", metavar="SCENE", help=scene_help)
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
    spectral.add_argument("scenes", nargs="+", metavar="SCENE", help=scene_help)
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
                   "Adam on the drjit backend's gradients, from a start scene; writes the fitted scene as a complete "
                   "scene file and, with --report, a loss plot.")
    fit.add_argument("target", help="target image: .exr, .npz or .png, as raycast render writes it")
    fit.add_argument("--scene", required=True, metavar="START", help="the start " + scene_help)
    fit.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the start scene (repeatable)")
    fit.add_argument("--free", nargs="+", required=True, metavar="FIELD",
                     help="fields to recover, e.g. lights[0].color spheres[1].albedo")
    fit.add_argument("--steps", type=lambda text: _integer(text, 1, 100_000), default=200, metavar="N",
                     help="Adam steps (1..100000; default 200)")
    fit.add_argument("--out", default="fit.toml", type=OUTPUT_FILE, metavar="FIT",
                     help="the fitted scene file (default fit.toml)")
    fit.add_argument("--report", default=None, type=OUTPUT_FOLDER, metavar="DIR",
                     help="write the loss plot (loss.png) here")
    fit.add_argument("--encode", choices=("linear", "srgb"), default="linear",
                     help="how a PNG target is encoded (default linear, as raycast render writes it)")
    return parser


def run_render(args) -> int:
    """``raycast render SCENE -o OUT``: render one scene file."""
    from reference import load_scene, render, save
    from reference.output import check_output_path, outputs_for

    out = check_output_path(args.out)
    if args.encode is not None and out.suffix.lower() != ".png":
        raise SceneError(f"--encode {args.encode}", "", f"applies to .png only, not {out.suffix} (linear values)")
    scene = load_scene(args.scene, args.set)
    result = render(scene, outputs=outputs_for(out))
    save(result, out, args.encode or "linear")
    _notice_overflow(scene, result.image)
    return 0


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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``raycast`` console script."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or a usage error already reported in one line
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    key = args.command if args.command != "validate" else f"validate {args.kind}"
    module, function = _RUNNERS[key].split(":")
    try:
        return getattr(importlib.import_module(module), function)(args) or EXIT_OK
    except SceneError as error:
        print(error, file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"raycast {key}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED

