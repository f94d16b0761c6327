"""Backend bugs the campaign found, each kept as a test on its shrunk scene (docs/campaign.md).

- ``tests/data/campaign/backends-31.toml`` (scenes 31 and 340 of seed 1): a camera exactly on a sphere's surface
  with ``numerics = "report"``, where the report's view vector ``-P/|P|`` is ``0/0`` at the hit ``P = 0``
  (docs/stability.md, "Where the report's formula breaks"). The hit sphere's specular weight is 0, another
  sphere's is not, so the drjit kernel computed the specular term for every hit and ``0 * nan`` made the pixel
  NaN, where the NumPy backend (which skips terms whose weights are 0 on a tile's spheres) gave the ambient
  term. A weight of 0 now adds nothing in both (:func:`reference.equations.shading.add_light`). The backends
  check found it once it compared non-finite pixels as values; before, ``|nan - x| > bound`` was false.

- ``tests/data/campaign/fixed/backends-1724.toml`` (scene 1724 of the 2,000-scene campaign): a specular exponent
  ``k = 821.6`` and ``v.R = 0.4217``, so ``(v.R)^k = 2^-1023.8``, a subnormal the report's equation makes about
  ``5e-309``. Dr.Jit 1.5's float64 ``exp2`` (``dr.power`` is ``exp2(k log2 b)``) returns ``-inf`` for arguments in
  ``[-1024, -1023.5)``, so the drjit backend's pixel was ``-inf`` where the NumPy backend's was the ambient term.
  :func:`reference.drjit_backend.ops.power` now sets a negative power (none is, of a positive base) to 0, the value
  ``exp2`` already gives below ``2^-1022``.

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


def test_the_drjit_power_is_never_negative_where_exp2_wraps():
    """``b^k`` with ``k log2 b`` across ``[-1025, -1022]``, ``k`` opaque and known while tracing: never negative,
    and NumPy's value within the subnormals ``exp2`` flushes (below ``2^-1022``)."""
    dr = pytest.importorskip("drjit", reason="drjit is not installed")
    import numpy as np
    from reference.drjit_backend.device import types
    from reference.drjit_backend.ops import power

    Float = types("float64").Float
    k = 821.63043179168
    b = np.exp2(np.linspace(-1025.0, -1022.0, 3001) / k)
    truth = b**k
    for exponent in (dr.opaque(Float, k), k):
        got = np.asarray(power(Float(b), exponent).numpy())
        assert (got >= 0).all() and np.all(np.abs(got - truth) <= 2.0**-1022), got[got < 0][:3]
    assert np.asarray(dr.exp2(Float([-1023.75])).numpy())[0] == -np.inf  # Dr.Jit's own: the fix is still needed


OPEN = sorted((ROOT / "paper" / "generated" / "data" / "campaign_failures").glob("*.toml"))


@pytest.mark.validation
@pytest.mark.xfail(strict=True, reason="found by the committed campaign and not fixed yet (docs/campaign.md)")
@pytest.mark.parametrize("path", OPEN, ids=lambda path: path.stem)
def test_an_open_failure_passes_its_check(path, mi, chosen_variant):
    from validation.campaign.worker import Settings, run_check

    outcome = run_check(path.stem.split("-")[0], tomllib.loads(path.read_text()), str(path),
                        Settings(seed=1, variant=chosen_variant[0], shrink=False))
    assert outcome.verdict == "pass", outcome.message
