"""Where the drjit backend's unrolled sphere tests stop paying: ``python scripts/crossover.py [--json FILE]``.

Renders :func:`validation.many_spheres.sphere_field` scenes of 1 to 32
spheres (two lights, shadows on, 512^2, float32) with the kernel's two
strategies, interleaved round by round: every sphere tested, unrolled
(:func:`reference.drjit_backend.kernel._nearest_unrolled` and the unrolled
shadow tests), and the culling lists in symbolic loops. It prints, per count,
the median seconds of each and their ratio (median and range over the
rounds); the crossover is the largest count at which unrolled is still
faster, which :data:`reference.drjit_backend.kernel.UNROLLED_SPHERES` states.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reference.drjit_backend import kernel  # noqa: E402  (chooses the libLLVM first)
from reference.drjit_backend.render import render  # noqa: E402
from validation.many_spheres import sphere_field  # noqa: E402

COUNTS = (1, 2, 4, 8, 12, 16, 24, 32)
ROUNDS = 5


def seconds(scene, unrolled_up_to: int) -> float:
    """One render's seconds with spheres unrolled up to ``unrolled_up_to`` (warm kernel cache)."""
    with mock.patch.object(kernel, "UNROLLED_SPHERES", unrolled_up_to):
        start = time.perf_counter()
        render(scene, ("image",))
        return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None, help="write the points here")
    parser.add_argument("--resolution", type=int, default=512)
    args = parser.parse_args(argv)
    rows = []
    for count in COUNTS:
        scene = sphere_field(count, resolution=args.resolution)
        scene = replace(scene, render=replace(scene.render, shadows=True, precision="float32", backend="drjit"))
        seconds(scene, count), seconds(scene, 0)  # warm-up: both kernels compiled
        pairs = [(seconds(scene, count), seconds(scene, 0)) for _ in range(ROUNDS)]
        ratios = [culled / unrolled for unrolled, culled in pairs]
        rows.append({"spheres": count, "unrolled_seconds": statistics.median(p[0] for p in pairs),
                     "culled_seconds": statistics.median(p[1] for p in pairs),
                     "culled_over_unrolled": statistics.median(ratios),
                     "spread": [min(ratios), max(ratios)]})
        row = rows[-1]
        print(f"{count:3d} spheres: unrolled {row['unrolled_seconds'] * 1e3:7.2f} ms, culled "
              f"{row['culled_seconds'] * 1e3:7.2f} ms, culled/unrolled {row['culled_over_unrolled']:.2f} "
              f"({row['spread'][0]:.2f}-{row['spread'][1]:.2f})", flush=True)
    faster = [row["spheres"] for row in rows if row["culled_over_unrolled"] > 1]
    print(f"unrolled is faster up to {max(faster) if faster else 0} spheres (kernel.UNROLLED_SPHERES = "
          f"{kernel.UNROLLED_SPHERES})")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
