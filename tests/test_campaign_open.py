"""What the campaign found that is not fixed yet, each a strict xfail with its shrunk scene (docs/campaign.md).

- ``tests/data/campaign/backends-31.toml`` (scenes 31 and 340 of seed 1): a camera exactly on a sphere's surface
  with ``numerics = "report"``, where the report's view vector ``-P/|P|`` is ``0/0`` at the hit ``P = 0``
  (docs/stability.md, "Where the report's formula breaks"). The two backends disagree there: the NumPy
  backend's image is finite (the sphere's ambient term), the drjit backend's NaN. The backends check found it
  once it compared non-finite pixels as values; before, ``|nan - x| > bound`` was false and the scene passed.
"""

from __future__ import annotations

import tomllib

import pytest

from validation_fixtures import ROOT

SCENE = ROOT / "tests" / "data" / "campaign" / "backends-31.toml"


@pytest.mark.xfail(strict=True, reason="the backends disagree at P = 0 in report numerics (NaN in drjit, finite in "
                                       "NumPy); a fix belongs in the backends")
def test_the_backends_agree_where_the_camera_is_on_a_surface():
    from validation.campaign.worker import Settings, run_check

    outcome = run_check("backends", tomllib.loads(SCENE.read_text()), str(SCENE), Settings(seed=1, variant=""))
    assert outcome.verdict == "pass", outcome.message
