"""The drjit backend's culling lists (reference.drjit_backend.scene_arrays): built by array operations, they
list per cell exactly the items whose box covers it, in item order, as a loop over cells and items would."""

import numpy as np
import pytest

pytest.importorskip("drjit", reason="drjit is not installed")

from reference.drjit_backend import scene_arrays  # noqa: E402


def _by_loops(lo_u, hi_u, lo_v, hi_v, cells, base, total):
    """The lists by the definition: per cell of each grid, the items whose inclusive box covers it, in order."""
    lists = [[] for _ in range(total)]
    for item, box in enumerate(zip(lo_u, hi_u, lo_v, hi_v, cells, base)):
        a, b, c, d, side, first = (int(x) for x in box)
        for u in range(max(a, 0), min(b, side - 1) + 1):
            for v in range(max(c, 0), min(d, side - 1) + 1):
                lists[first + u * side + v].append(item)
    start = np.cumsum([0] + [len(cell) for cell in lists])
    return start, np.array([item for cell in lists for item in cell] + [0])


@pytest.mark.parametrize("seed", range(40))
def test_the_lists_are_those_of_loops_over_cells_and_items(seed):
    rng = np.random.default_rng(seed)
    grids = int(rng.integers(1, 4))
    side = rng.integers(1, 7, grids)
    base = np.cumsum(side ** 2) - side ** 2
    count = int(rng.integers(1, 30))
    # boxes partly or wholly outside their grid, empty ones (hi < lo), and whole-grid ones
    lo_u, lo_v = (rng.integers(-3, 8, grids * count) for _ in range(2))
    hi_u, hi_v = lo_u + rng.integers(-2, 6, grids * count), lo_v + rng.integers(-2, 6, grids * count)
    cells, first = np.repeat(side, count), np.repeat(base, count)
    total = int((side ** 2).sum())
    start, index = scene_arrays._csr_arrays(lo_u, hi_u, lo_v, hi_v, cells, first, total)
    want_start, want_index = _by_loops(lo_u, hi_u, lo_v, hi_v, cells, first, total)
    np.testing.assert_array_equal(start, want_start)
    np.testing.assert_array_equal(index, want_index)

