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

A failure of a committed campaign not fixed yet would be in ``paper/generated/data/campaign_failures/``, listed
in docs/campaign.md, and a strict xfail below, so that its fix shows as a test to turn on; none is open.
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


def test_no_failure_of_the_committed_campaign_is_left_open():
    """Every failure the committed campaign found is fixed and kept in tests/data/campaign/fixed/ (its
    2,000-scene run's scenes 1425, 1442, 1637 and 1724 among them). A failure not fixed goes in
    paper/generated/data/campaign_failures/, listed in docs/campaign.md, and is a strict xfail here: its
    check run as tests/test_campaign_failures.py runs the fixed ones, so that its fix shows as a test to turn on."""
    assert OPEN == [], [path.name for path in OPEN]
