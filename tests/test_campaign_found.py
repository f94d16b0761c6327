"""Backend bugs the campaign found, each kept as a test on its shrunk scene (docs/campaign.md).

- ``tests/data/campaign/backends-31.toml`` (scenes 31 and 340 of seed 1): a camera exactly on a sphere's surface
  with ``numerics = "report"``, where the report's view vector ``-P/|P|`` is ``0/0`` at the hit ``P = 0``
  (docs/stability.md, "Where the report's formula breaks"). The hit sphere's specular weight is 0, another
  sphere's is not, so the drjit kernel computed the specular term for every hit and ``0 * nan`` made the pixel
  NaN, where the NumPy backend (which skips terms whose weights are 0 on a tile's spheres) gave the ambient
  term. A weight of 0 now adds nothing in both (:func:`reference.equations.shading.add_light`). The backends
  check found it once it compared non-finite pixels as values; before, ``|nan - x| > bound`` was false.

The failures of the committed campaign not fixed yet (``paper/generated/data/campaign_failures/``, listed in
docs/campaign.md) are strict xfails below, so that a fix shows as a test to turn on.
"""

from __future__ import annotations

import tomllib

import pytest

from validation_fixtures import ROOT, chosen_variant, mi  # noqa: F401

SCENE = ROOT / "tests" / "data" / "campaign" / "backends-31.toml"


def test_the_backends_agree_where_the_camera_is_on_a_surface():
    from validation.campaign.worker import Settings, run_check

    outcome = run_check("backends", tomllib.loads(SCENE.read_text()), str(SCENE), Settings(seed=1, variant=""))
    assert outcome.verdict == "pass", outcome.message


OPEN = sorted((ROOT / "paper" / "generated" / "data" / "campaign_failures").glob("*.toml"))


@pytest.mark.validation
@pytest.mark.xfail(strict=True, reason="found by the committed campaign and not fixed yet (docs/campaign.md)")
@pytest.mark.parametrize("path", OPEN, ids=lambda path: path.stem)
def test_an_open_failure_passes_its_check(path, mi, chosen_variant):
    from validation.campaign.worker import Settings, run_check

    outcome = run_check(path.stem.split("-")[0], tomllib.loads(path.read_text()), str(path),
                        Settings(seed=1, variant=chosen_variant[0], shrink=False))
    assert outcome.verdict == "pass", outcome.message
