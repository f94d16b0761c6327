"""The boundary term of geometric gradients: against closed forms and against converged finite differences.

Finite differences are of :func:`reference.render`'s image at the same
``samples`` as the gradient (the image the gradient is the derivative of),
central, at two steps large enough that the edges cross many of the
lattice's points; their mean is the reference and half their difference
its spread. A check asks ``|ours - fd| <= max(1 % |fd|, spread)`` and
that the spread itself is under 2 % (else the check could not fail).
"""

import platform
from dataclasses import replace

import numpy as np
import pytest

import reference
from reference.drjit_backend import boundary
from reference.drjit_backend.gradients import field_value
from reference.scenefile import apply_override, scene_to_dict
from tests.conftest import make_scene

dr = pytest.importorskip("drjit")


def total(image):
    return dr.sum(image, axis=None).array


def perturbed(scene, field, component, delta):
    """``scene`` with one component of ``field`` moved by ``delta``, validated as a scene file is."""
    value = field_value(scene, field)
    values = list(value) if isinstance(value, tuple) else [value]
    values[component] += delta
    text = "[" + ", ".join(repr(float(v)) for v in values) + "]" if isinstance(value, tuple) else repr(values[0])
    return reference.scene_from_dict(apply_override(scene_to_dict(scene), f"{field}={text}", scene.source),
                                     scene.source)


def finite_difference(scene, field, component, steps, weights=None):
    """Central differences of ``sum(weights * image)`` at each step: ``(mean, spread)``."""
    weights = 1.0 if weights is None else weights
    values = []
    for h in steps:
        plus, minus = (float((weights * reference.render(perturbed(scene, field, component, s * h)).image).sum())
                       for s in (1, -1))
        values.append((plus - minus) / (2 * h))
    return float(np.mean(values)), float(np.ptp(values) / 2)


def extrapolated_difference(scene, field, component, h, weights=None):
    """Central differences of ``sum(weights * image)`` at ``h``, ``2h``, ``4h`` extrapolated to 0
    (:func:`validation.edge_gradients.richardson`): ``(value, spread)``."""
    from validation.edge_gradients import richardson

    return richardson([finite_difference(scene, field, component, (s,), weights)[0] for s in (h, 2 * h, 4 * h)])


def edge_difference(scene, field, component, weights=None, **quadrature):
    """Central differences of ``sum(weights * I)`` at :data:`validation.edge_gradients.EDGE_STEPS`
    extrapolated to 0, ``I`` the pixel integrals by the quadrature that follows the edges
    (:func:`validation.edge_gradients.edge_integrals`, its ``rows`` and ``nodes`` in ``quadrature``):
    ``(value, spread)``."""
    from validation.edge_gradients import EDGE_STEPS, edge_integrals, richardson

    weights = 1.0 if weights is None else weights
    values = []
    for h in EDGE_STEPS:
        plus, minus = (edge_integrals(perturbed(scene, field, component, s * h), **quadrature) for s in (1, -1))
        values.append(float((weights * (plus - minus)).sum() / (2 * h)))
    return richardson(values)


def check(scene, fields, steps=(0.02, 0.04), loss=total, weights=None, extrapolate=False):
    """Each ``(field, component)`` of ``fields``: the gradient against central differences (``extrapolate``:
    at ``steps[0]`` times 1, 2, 4, extrapolated to 0); returns the rows ``(field, component, ours, fd,
    spread)``."""
    _, grads = reference.gradient(scene, loss, sorted({f for f, _ in fields}))
    rows = []
    for field, component in fields:
        ours = float(np.atleast_1d(grads[field])[component])
        fd, spread = (extrapolated_difference(scene, field, component, steps[0], weights) if extrapolate else
                      finite_difference(scene, field, component, steps, weights))
        rows.append((field, component, ours, fd, spread))
        assert spread < 0.02 * abs(fd), (field, component, fd, spread)  # a check that can fail
        assert abs(ours - fd) <= max(0.01 * abs(fd), spread), (field, component, ours, fd, spread)
    return rows


def scene_of(spheres, lights=(), size=24, samples=64, shadows=True, **render):
    return make_scene(spheres, lights, camera={"resolution": [size, size]},
                      render={"backend": "drjit", "samples": samples, "shadows": shadows, **render})


FRONT = {"center": [0.1, 0.15, 4.0], "radius": 0.7, "albedo": [0.9, 0.5, 0.3], "ambient": 0.1}
BACK = {"center": [0.0, -0.3, 9.0], "radius": 4.0, "albedo": [0.4, 0.8, 0.6], "ambient": 0.1}
SUN = {"direction": [0.5, 0.6, -1.0]}
LAMP = {"position": [2.0, 3.0, -2.0]}


# --- closed forms ----------------------------------------------------------------------------------


def silhouette_area(centre, r):
    """The area of a sphere's silhouette in the plane of ray slopes, line by line: along each line of
    constant ``y`` the discriminant is a quadratic in ``x`` whose roots are ``2 sqrt(disc)/alpha`` apart;
    their distance integrated over ``y`` by Gauss-Legendre after ``y = m - h cos t`` (the width vanishes as
    a square root at both ends)."""
    A, B, C = centre
    D = A * A + B * B + C * C - r * r
    alpha = D - A * A

    def width(y):
        b = B * y + C
        return 2 * np.sqrt(np.maximum((A * b) ** 2 + alpha * (b * b - (y * y + 1) * D), 0)) / alpha

    # the y range: where the width's radicand is 0, a quadratic in y
    qa = A * A * B * B + alpha * (B * B - D)
    qb = 2 * A * A * B * C + 2 * alpha * B * C
    qc = A * A * C * C + alpha * (C * C - D)
    root = np.sqrt(qb * qb - 4 * qa * qc)
    y0, y1 = sorted(((-qb - root) / (2 * qa), (-qb + root) / (2 * qa)))
    t, w = np.polynomial.legendre.leggauss(200)
    t = (t + 1) * np.pi / 2
    m, h = (y0 + y1) / 2, (y1 - y0) / 2
    return float(np.sum(w * np.pi / 2 * width(m - h * np.cos(t)) * h * np.sin(t)))


def near_arc(circle, centre, points):
    """The stretch of a circle on the sphere of ``centre`` (``(middle, radius, normal)``) where the sphere
    faces the camera, ``(p - c).p < 0``, as ``points`` points from end to end, its ends where it crosses the
    rim found by bisection."""
    from reference.equations import edges

    def near(phi):
        p = edges.circle_points(*circle, phi)
        return np.einsum("kc,kc->k", p - centre, p) < 0

    phi = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    seen = near(phi)
    ends = []
    for i in np.flatnonzero(seen != np.roll(seen, 1)):  # bisect between phi[i - 1] and phi[i]
        lo, hi = phi[i] - (phi[1] - phi[0]), phi[i]
        for _ in range(60):
            middle = (lo + hi) / 2
            lo, hi = (lo, middle) if near(np.array([middle]))[0] == seen[i] else (middle, hi)
        ends.append((hi, seen[i]))
    start = next(phi for phi, entering in ends if entering)
    stop = next(phi for phi, entering in ends if not entering)
    return edges.circle_points(*circle, np.linspace(start, stop + (2 * np.pi if stop < start else 0), points))


def band_side_areas(centre, r, axis, points=100_000):
    """The areas, in the plane of ray slopes, of a sphere's silhouette and of the part of it where the near
    hit's ``n.axis > 0`` (the band edge ``u = 0``, a great circle), as polygons of ``points`` vertices (the
    shoelace formula): the silhouette's circle, and the great circle's near-side arc (where the sphere faces
    the camera), its ends where it crosses the rim found by bisection, closed along the silhouette on the
    arc's side."""
    from reference.equations import edges

    centre, axis = np.asarray(centre, np.float64), np.asarray(axis, np.float64)

    def image(p):
        return p[:, :2] / p[:, 2:]

    def area(q):
        return 0.5 * abs(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]))

    rim = edges.tangency_circle((0.0, 0.0, 0.0), centre, r)
    arc = near_arc(edges.band_circle(centre, r, axis, 0.0), centre, points)
    middle, radius, normal = rim
    u = arc[0] - middle
    u /= np.linalg.norm(u)
    w = np.cross(normal / np.linalg.norm(normal), u)
    turn = np.arctan2((arc[-1] - middle) @ w, (arc[-1] - middle) @ u)  # from the arc's start to its end
    closing = []
    for way in (turn - 2 * np.pi * np.sign(turn), turn):  # back from the arc's end to its start, either way
        t = np.linspace(way, 0, points)
        ring = middle + radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
        closing.append((((ring[points // 2] - centre) / r) @ axis, ring))
    ring = max(closing, key=lambda side: side[0])[1]  # the way round on the side n.axis > 0
    circle = edges.circle_points(*rim, np.linspace(0, 2 * np.pi, points, endpoint=False))
    return area(image(circle)), area(np.concatenate([image(arc), image(ring)]))


#: A sphere lit by its ambient weight alone, in two bands (albedo 0.2 where ``n.axis > 0``, 1 below) whose
#: axis is 20 degrees from the sphere's direction toward the camera: the bands' edge, a great circle,
#: crosses the rim obliquely, and its image runs close to the silhouette (a probe's sphere).
OBLIQUE = {"center": [-0.23016321449919985, 0.29049616335145423, 5.26261434547538], "radius": 0.6042826022174581,
           "ambient": 1.0, "lambert": 0.0,
           "albedo": {"pattern": "stripes", "axis": [0.38268991494507254, -0.0517428469170819, -0.9224267487406514],
                      "count": 2, "low": 0.2, "high": 1.0}}


@pytest.mark.parametrize("broken", [None, "sides", "spans"])
def test_a_bands_edge_across_the_rim_moves_as_its_areas(broken, monkeypatch):
    """The image's sum of :data:`OBLIQUE` is ``(L_- A + (L_+ - L_-) A_+)/|p|`` per channel (``A`` the
    silhouette's area, ``A_+`` its part where ``n.axis > 0``, :func:`band_side_areas`): its derivative in the
    centre, by differences of the areas at 1e-5, against ours to 1e-3 of the largest component (measured:
    3.5e-5; the silhouette's and the band's parts, -41 and 41 in x, cancel to 0.7). Negative controls: the
    jumps' sides at the whole :data:`~reference.drjit_backend.boundary.SIDE` up to the rim (a stretch of the
    band's edge by the silhouette took a jump of 0: 9.3e-3), or the band's nodes over its whole circle, the
    stretch past the rim dropped (the end's arcs too long or short: 6.3e-3). The edge-following reference
    gives the areas' derivative to 1e-5 (measured: 1.7e-7)."""
    from reference.camera import move_universe

    scene = make_scene([OBLIQUE], [], camera={"resolution": [20, 20]}, render={"backend": "drjit", "samples": 16})
    shading = boundary.Shading(move_universe(scene))
    centre, axis = np.array(OBLIQUE["center"]), np.array(OBLIQUE["albedo"]["axis"])
    view = -centre / np.linalg.norm(centre)
    across = axis - (axis @ view) * view
    # the near points whose normals are the sphere's toward the camera (n.axis = cos 20 degrees) and 80 degrees
    # from it away from the axis (n.axis = -0.17): the three channels' radiance on either side
    sides = [view, np.cos(np.radians(80)) * view - np.sin(np.radians(80)) * across / np.linalg.norm(across)]
    plus, minus = (shading.at((centre + OBLIQUE["radius"] * n)[None, :2] / (centre + OBLIQUE["radius"] * n)[2]).sum()
                   for n in sides)
    h, exact = 1e-5, []
    for k in range(3):
        sums = []
        for sign in (1, -1):
            moved = centre.copy()
            moved[k] += sign * h
            disc, part = band_side_areas(moved, OBLIQUE["radius"], axis)
            sums.append((minus * disc + (plus - minus) * part) / boundary.edges.pixel_area(move_universe(scene).camera))
        exact.append((sums[0] - sums[1]) / (2 * h))
    if broken == "sides":
        monkeypatch.setattr(boundary, "sides", lambda curve, s, normal, side, spheres: np.full(len(s), float(side)))
    elif broken == "spans":
        spans = boundary._spans
        monkeypatch.setattr(boundary, "_spans", lambda spec, ends, cast: spans(spec, ends, cast)
                            if spec.cast is not None else [spec])
    ours = reference.gradient(scene, total, ["spheres[0].center"])[1]["spheres[0].center"]
    error = np.abs(ours - exact).max() / np.abs(exact).max()
    assert error > 3e-3 if broken else error <= 1e-3, (ours, exact)
    if not broken:  # the edge-following reference, which cuts at the band's edge, as the areas
        following = [edge_difference(scene, "spheres[0].center", k)[0] for k in range(3)]
        np.testing.assert_allclose(following, exact, rtol=0, atol=1e-5 * np.abs(exact).max())


def seen_area(centre, r, other, other_r, points=200_000):
    """The area, in the plane of ray slopes, of the part of a sphere's silhouette that a large sphere it meets
    (``other``) leaves seen, as a polygon (the shoelace formula): the circle where they meet over its stretch
    on the sphere's near side (its ends found by bisection), closed along the silhouette's stretch outside
    the other sphere."""
    from reference.equations import edges

    centre, other = np.asarray(centre, np.float64), np.asarray(other, np.float64)

    def image(p):
        return p[:, :2] / p[:, 2:]

    arc = near_arc(edges.intersection_circle(centre, r, other, other_r), centre, points)
    middle, radius, normal = edges.tangency_circle((0.0, 0.0, 0.0), centre, r)
    u = arc[0] - middle
    u /= np.linalg.norm(u)
    w = np.cross(normal / np.linalg.norm(normal), u)
    turn = np.arctan2((arc[-1] - middle) @ w, (arc[-1] - middle) @ u)
    for way in (turn - 2 * np.pi * np.sign(turn), turn):  # back from the arc's end to its start, outside
        t = np.linspace(way, 0, points)
        ring = middle + radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
        if np.linalg.norm(ring[points // 2] - other) > other_r:
            q = np.concatenate([image(arc), image(ring)])
            return 0.5 * abs(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]))
    raise AssertionError("no stretch of the silhouette outside the other sphere")


@pytest.mark.parametrize("broken", [False, True])
def test_a_silhouette_that_passes_into_a_sphere_it_meets_moves_as_its_seen_area(broken, monkeypatch):
    """A sphere lit by its ambient weight alone, poking into a large one (a probe's scene): the image's sum
    is ``(L_1 - L_2) A/|p|`` plus what does not move with it, ``A`` its seen area (:func:`seen_area`). The
    derivative in its radius and centre, by differences of ``A`` at 1e-5, against ours to 1e-3 of the largest
    component (measured: 2.4e-6). Where the silhouette passes into the large sphere its sphere's side was
    judged seen at the side's ray, not at the tangency point (negative control): that place lay a hundredth
    of a radian off along the silhouette, 3.1e-3."""
    sphere = {"center": [0.1879, -0.0819, 5.1674], "radius": 0.6497, "ambient": 1.0, "lambert": 0.0,
              "albedo": [0.3, 0.5, 0.7]}
    large = {"center": [0.0, -0.3, 9.0], "radius": 4.0, "ambient": 1.0, "lambert": 0.0, "albedo": [0.4, 0.8, 0.6]}
    scene = make_scene([sphere, large], [], camera={"resolution": [20, 20]}, render={"backend": "drjit", "samples": 16})
    from reference.camera import move_universe

    pixel = boundary.edges.pixel_area(move_universe(scene).camera)
    jump = sum(sphere["albedo"]) - sum(large["albedo"])  # the three channels' radiance, ambient 1
    centre, h, exact = np.array(sphere["center"]), 1e-5, []
    for k in range(4):  # the radius, then the centre
        moved = [(centre, sphere["radius"] + sign * h) if k == 0 else (centre + sign * h * np.eye(3)[k - 1],
                 sphere["radius"]) for sign in (1, -1)]
        areas = [seen_area(c, r, large["center"], large["radius"]) for c, r in moved]
        exact.append(jump * (areas[0] - areas[1]) / (2 * h) / pixel)
    if broken:
        monkeypatch.setattr(boundary, "_tangent_side", lambda front, z, rim, owner: front[:len(rim)])
    _, grads = reference.gradient(scene, total, ["spheres[0].radius", "spheres[0].center"])
    ours = np.array([grads["spheres[0].radius"], *grads["spheres[0].center"]])
    error = np.abs(ours - exact).max() / np.abs(exact).max()
    assert error > 2e-3 if broken else error <= 1e-3, (ours, exact)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_a_flat_spheres_silhouette_moves_as_its_area_grows(precision):
    """An ambient-only sphere on black: the image's sum is the silhouette's area in pixels, whose derivative
    in the radius and each centre component is known without the boundary term's quadrature."""
    scene = scene_of([{"center": [0.1, 0.05, 4.0], "radius": 0.7, "ambient": 1.0, "lambert": 0.0}], size=16,
                     samples=1, shadows=False, precision=precision)
    _, grads = reference.gradient(scene, total, ["spheres[0].radius", "spheres[0].center"])
    pixel = (1.0 / 16) ** 2
    scale = reference.render(scene).dynamic_range_scale
    centre, r, h = np.array([0.1, 0.05, 4.0]), 0.7, 1e-6
    exact = [3 * scale * (silhouette_area(centre, r + h) - silhouette_area(centre, r - h)) / (2 * h) / pixel]
    for k in range(3):
        e = np.eye(3)[k] * h
        exact.append(3 * scale * (silhouette_area(centre + e, r) - silhouette_area(centre - e, r)) / (2 * h) / pixel)
    ours = [grads["spheres[0].radius"], *grads["spheres[0].center"]]
    np.testing.assert_allclose(ours, exact, rtol=1e-4 if precision == "float64" else 1e-3)


def test_the_edge_following_reference_integrates_a_flat_silhouette_exactly():
    """:func:`validation.edge_gradients.edge_integrals` (the pixel integrals by a quadrature cut at every
    edge, tangency and crossing) on an ambient-only sphere on black: the image's sum is the silhouette's
    area in pixels, and its differences at a step of 1e-5 its derivative in the radius (closed forms)."""
    from validation.edge_gradients import edge_integrals

    sphere = {"center": [0.1, 0.05, 4.0], "radius": 0.7, "ambient": 1.0, "lambert": 0.0}
    scene = scene_of([sphere], size=16, samples=1, shadows=False)
    pixel = (1.0 / 16) ** 2
    scale = reference.render(scene).dynamic_range_scale
    centre, r, h = np.array([0.1, 0.05, 4.0]), 0.7, 1e-5
    np.testing.assert_allclose(edge_integrals(scene).sum(), 3 * scale * silhouette_area(centre, r) / pixel,
                               rtol=1e-9)
    plus, minus = (edge_integrals(perturbed(scene, "spheres[0].radius", 0, s * h)).sum() for s in (1, -1))
    exact = 3 * scale * (silhouette_area(centre, r + h) - silhouette_area(centre, r - h)) / (2 * h) / pixel
    np.testing.assert_allclose((plus - minus) / (2 * h), exact, rtol=1e-6)


def test_the_quadrature_error_falls_faster_than_the_nodes_grow(monkeypatch):
    """Silhouette, occlusion and a shadow edge meeting it, and pixel weights that differ from pixel to pixel:
    against 512 nodes a pixel, each 4 times the nodes cut the error by more than 4 (measured: about 1/K^1.5),
    and the default's (16) is below 1e-4 of the largest component."""
    scene = scene_of([FRONT, BACK], [SUN], size=16, samples=4)
    weights = np.random.default_rng(0).uniform(0.5, 1.5, (16, 16, 3))
    T = reference.drjit_backend.device.types("float64")

    def loss(image):
        return dr.sum(image * T.Tensor(weights), axis=None).array

    def at(nodes):
        monkeypatch.setattr(boundary, "NODES_PER_PIXEL", nodes)
        monkeypatch.setattr(boundary, "MIN_NODES", 8)
        _, grads = reference.gradient(scene, loss, ["spheres[0].center", "spheres[0].radius"])
        return np.array([*grads["spheres[0].center"], grads["spheres[0].radius"]])

    best = at(512)
    errors = [np.abs(at(n) - best).max() / np.abs(best).max() for n in (4, 16, 64)]
    assert errors[1] < errors[0] / 4 and errors[2] < errors[1] / 4 and errors[1] < 1e-4, errors


def _wide_kernels(call, width):
    """The kernels of ``width`` lanes that ``call()`` launches (the second call: the first may compile)."""
    call()
    dr.kernel_history()  # empties it
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        call()
        history = dr.kernel_history()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    return [k for k in history if k["type"] == dr.KernelType.JIT and k["size"] == width]


def test_the_reverse_pass_is_one_kernel_over_the_samples():
    """The interior term costs the render's kernels and one more: the reverse pass, every field's derivative
    in it. A differentiated value of one entry (a sphere's centre read for the whole image, a light's
    direction) takes its derivative by a reduction of its own, a kernel each that runs the reverse pass
    again: 11 such kernels for a centre, a radius and a direction of two spheres, and the gradient cost 7
    renders."""
    scene = scene_of([FRONT, BACK], [LAMP, SUN], size=16, samples=4)
    fields = ["spheres[0].center", "spheres[0].radius", "spheres[1].albedo", "lights[0].position",
              "lights[1].direction", "lights[1].color", "camera.position"]
    width = 16 * 16 * 16
    rendered = _wide_kernels(lambda: reference.render(scene), width)
    differentiated = _wide_kernels(lambda: reference.gradient(scene, total, fields, boundary=False), width)
    assert len(rendered) >= 1 and len(differentiated) == len(rendered) + 1, (len(rendered), len(differentiated))


def test_without_the_boundary_term_the_radius_has_the_wrong_sign():
    """The issue's scene: the interior term alone (today's automatic differentiation, and Mitsuba's
    ``direct``) gives the radius's derivative of the image's sum the wrong sign; with it, finite differences'."""
    scene = scene_of([FRONT, BACK], [SUN], size=16)
    _, interior = reference.gradient(scene, total, ["spheres[0].radius"], boundary=False)
    _, full = reference.gradient(scene, total, ["spheres[0].radius"])
    fd, spread = finite_difference(scene, "spheres[0].radius", 0, (0.02, 0.04))
    assert interior["spheres[0].radius"] * fd < 0 and abs(full["spheres[0].radius"] - fd) <= max(0.01 * abs(fd), spread)


# --- each kind of edge against finite differences ------------------------------------------------


def test_silhouette_on_the_background():
    check(scene_of([{**FRONT, "specular": 0.3}], [SUN], shadows=False),
          [("spheres[0].center", 0), ("spheres[0].radius", 0)])


def test_occlusion_and_a_directional_shadow():
    check(scene_of([FRONT, BACK], [SUN]), [("spheres[0].center", 1), ("lights[0].direction", 0)])


@pytest.mark.slow
def test_occlusion_and_a_directional_shadow_every_field():
    check(scene_of([FRONT, BACK], [SUN]), [("spheres[0].center", 0), ("spheres[0].center", 2),
                                         ("spheres[0].radius", 0), ("lights[0].direction", 1),
                                         ("spheres[1].radius", 0)])


def test_the_large_spheres_y_against_the_edge_following_reference():
    """The large sphere's centre y: the lattice's central differences do not converge in the step (5.32,
    5.44, 5.52, 5.62, 5.91 at 0.08 ... 0.005: at z = 9 a step of 0.005 moves its silhouette 0.013 pixels,
    under the lattice's 1/64), those of the quadrature that follows the edges do (:func:`edge_difference`:
    5.2797 to 1e-9 from steps of 2e-5 to 8e-5); ours within 1 % of them."""
    scene = scene_of([FRONT, BACK], [SUN])
    _, grads = reference.gradient(scene, total, ["spheres[1].center"])
    fd, spread = edge_difference(scene, "spheres[1].center", 1)
    assert spread < 1e-3 * abs(fd)
    assert abs(grads["spheres[1].center"][1] - fd) <= 0.01 * abs(fd), (grads["spheres[1].center"][1], fd)


def l2_case(size=24, samples=16):
    """The table's L2 loss on a small scene: the mean squared difference to the image with the front sphere
    moved by (0.05, -0.04, 0); the loss, and its derivative with respect to each pixel (the weights)."""
    scene = scene_of([FRONT, BACK], [SUN], size=size, samples=samples)
    target = reference.render(perturbed(perturbed(scene, "spheres[0].center", 0, 0.05), "spheres[0].center", 1,
                                        -0.04)).image
    image = reference.render(scene).image
    T = reference.drjit_backend.device.types("float64")
    goal = T.Tensor(target)

    def loss(image):
        return dr.mean(dr.square(image - goal), axis=None).array

    return scene, loss, 2 * (image - target) / image.size


def test_the_l2_loss_against_extrapolated_differences():
    """A loss that is not linear in the image: the boundary term weighs each pixel's jump by the loss's
    derivative at that pixel (exact: the loss is a smooth function of the pixels' box integrals). Central
    differences at 0.02 and 0.04 are 5-7 % off here, their O(h^2) error (the pixel weights change sign
    across the silhouette, 0.05 from the target's); extrapolated from 0.005, 0.01, 0.02 they are not."""
    scene, loss, weights = l2_case(24, 64)
    check(scene, [("spheres[0].center", 0), ("spheres[0].center", 1)], steps=(0.005,), loss=loss,
          weights=weights, extrapolate=True)


def test_the_l2_loss_in_the_radius_against_the_edge_following_reference():
    """The L2 loss's radius, whose central differences on the lattice do not converge in the step here:
    the front sphere's silhouette has an extreme a fraction of a pixel inside a pixel, and the steps that
    move an edge across enough of the lattice's points move that extreme across the pixel's edge, where the
    pixel's value goes as the 3/2 power of the depth. Against the differences of the pixel integrals by a
    quadrature that follows the edges (:func:`edge_difference`)."""
    scene, loss, weights = l2_case(24, 16)
    _, grads = reference.gradient(scene, loss, ["spheres[0].radius"])
    fd, spread = edge_difference(scene, "spheres[0].radius", 0, weights)
    assert spread < 1e-3 * abs(fd)
    assert abs(grads["spheres[0].radius"] - fd) <= 0.01 * abs(fd), (grads["spheres[0].radius"], fd)


HIGHLIGHT = {"center": [0.1, 0.0, 4.0], "radius": 0.8, "specular": 0.9, "lambert": 0.0, "ambient": 0.05,
             "albedo": [0.9, 0.6, 0.3]}


def test_a_highlight_near_the_silhouette_against_the_edge_following_reference(monkeypatch):
    """A specular sphere lit from the side has its highlight a pixel or two inside its silhouette, where the
    silhouette correction works: its share tapers to 0 (:func:`boundary._taper`), and its pieces are kept
    within half the lobe's width (:func:`boundary._lobe`). The centre's x (a sum whose two sides cancel to a
    tenth) within 0.5 % of the derivative of the pixel integrals (edge-following, at twice its default nodes:
    at the default the highlight leaves it 7 % off), at 24 x 24 (16^2 samples) and at the cost table's 64 x 64
    (4^2). Negative controls, each more than 1 % off: a share that stops at the window's end (at 64 x 64:
    measured 180 %), pieces that ignore the lobe (at 24 x 24: 80 %). Before either, x was 9 times too large."""
    mutants = {"window that stops": ("_taper", lambda x, *args: np.ones_like(x)),
               "no lobe": ("_lobe", lambda moved, k: np.inf)}
    for size, samples, mutant in ((24, 16, "no lobe"), (64, 4, "window that stops")):
        scene = scene_of([HIGHLIGHT], [{"direction": [1.0, 0.2, -0.25]}], size=size, samples=samples, shadows=False)
        ref, spread = edge_difference(scene, "spheres[0].center", 0, rows=24, nodes=12)
        assert spread < 1e-4 * abs(ref)
        ours = reference.gradient(scene, total, ["spheres[0].center"])[1]["spheres[0].center"][0]
        assert abs(ours / ref - 1) <= 5e-3, (size, ours, ref)
        with monkeypatch.context() as patch:
            patch.setattr(boundary, *mutants[mutant])
            broken = reference.gradient(scene, total, ["spheres[0].center"])[1]["spheres[0].center"][0]
        assert abs(broken / ref - 1) > 1e-2, (size, mutant, broken, ref)


def test_the_correction_follows_a_lobe_no_sharper_than_its_bound():
    """The pieces follow the specular lobe down to :data:`boundary.SHARPEST_LOBE`: an exponent past it takes
    that exponent's points, not more (the pieces grow as the exponent: unbounded, 10^6 would take some
    3 x 10^8 points), and a sharper lobe below it does take more."""
    from reference.camera import move_universe

    def points(exponent):
        scene = make_scene([{**FRONT, "specular": 0.5}, BACK], [SUN],
                           camera={"resolution": [32, 32], "specular_exponent": exponent},
                           render={"backend": "drjit", "samples": 4, "shadows": True})
        return sum(len(s) for _, s, *_ in boundary.correction_points(move_universe(scene), {0}, 4))

    bound = points(boundary.SHARPEST_LOBE)
    assert points(1e6) == bound
    assert points(20.0) < points(100.0) < bound


@pytest.mark.slow
def test_two_lights_shadows_and_highlights_against_the_edge_following_reference():
    """Two specular spheres, a directional and a point light, shadows on: the radius within 0.5 % of the
    edge-following reference, and that reference, whose shadow edges are each cast along their own light,
    within 0.1 % of central differences of the image at 64^2 samples (cast along the last light, it was 9 %
    off)."""
    spheres = [{**FRONT, "specular": 0.5}, {**BACK, "specular": 0.3}]
    scene = make_scene(spheres, [SUN, LAMP], camera={"resolution": [24, 24], "specular_exponent": 40},
                       render={"backend": "drjit", "samples": 16, "shadows": True})
    from dataclasses import replace

    _, grads = reference.gradient(scene, total, ["spheres[0].radius"])
    ref, spread = edge_difference(scene, "spheres[0].radius", 0)
    fd, fd_spread = finite_difference(replace(scene, render=replace(scene.render, samples=64)), "spheres[0].radius", 0,
                                      (0.02, 0.04))
    assert spread < 1e-4 * abs(ref) and fd_spread < 1e-3 * abs(fd)
    assert abs(ref - fd) <= 1e-3 * abs(fd), (ref, fd)
    assert abs(grads["spheres[0].radius"] - ref) <= 5e-3 * abs(ref), (grads["spheres[0].radius"], ref)


def test_a_point_lights_shadow():
    check(scene_of([FRONT, BACK], [LAMP], size=20), [("lights[0].position", 1)])


@pytest.mark.slow
def test_a_point_lights_shadow_every_field():
    check(scene_of([FRONT, BACK], [LAMP]), [("spheres[0].center", 0), ("spheres[0].center", 2),
                                          ("spheres[0].radius", 0), ("lights[0].position", 0),
                                          ("lights[0].position", 2)])


def test_intersecting_spheres():
    a = {"center": [-0.25, 0.0, 4.0], "radius": 0.6, "albedo": [0.9, 0.4, 0.2], "ambient": 0.2}
    b = {"center": [0.3, 0.1, 4.3], "radius": 0.6, "albedo": [0.2, 0.5, 0.9], "ambient": 0.2}
    check(scene_of([a, b], [SUN], shadows=False), [("spheres[0].center", 0), ("spheres[1].radius", 0)])


def test_stripes():
    striped = {"center": [0.0, 0.0, 4.0], "radius": 1.0, "ambient": 0.3,
               "albedo": {"pattern": "stripes", "axis": [1.0, 0.3, 0.0], "count": 6, "low": 0.2, "high": 1.0}}
    check(scene_of([striped], [SUN], shadows=False), [("spheres[0].center", 1), ("spheres[0].radius", 0)])


@pytest.mark.slow
def test_the_terminator_cuts_the_specular_term_where_shadows_are_on():
    shiny = {"center": [0.0, 0.0, 4.0], "radius": 1.0, "specular": 0.8, "lambert": 0.3, "ambient": 0.1}
    check(scene_of([shiny], [{"direction": [0.0, 1.0, 0.25]}]), [("spheres[0].center", 2), ("lights[0].direction", 2)])


def test_the_camera_position_moves_every_curve():
    check(scene_of([FRONT, BACK], [LAMP], size=20), [("camera.position", 0)])


def turned_scene(size=20, samples=64):
    """The front and back spheres, a point light and a directional one, seen from a turned camera."""
    return make_scene([FRONT, BACK], [LAMP, SUN],
                      camera={"resolution": [size, size], "yaw": 2.0, "pitch": -3.0, "roll": 10.0},
                      render={"backend": "drjit", "samples": samples, "shadows": True})


def ramp(size):
    """A loss ``sum(w * image)`` with weights that grow across the image, from 0.2 to 1.8 along the rows and
    half that along the columns, and the weights: a roll turns the image about its centre, which leaves the
    plain sum nearly as it was. (Weights that change from pixel to pixel at random leave central differences
    percents of noise from the samples' lattice, at any step.)"""
    u = np.linspace(-1, 1, size)
    weights = np.broadcast_to((1 + 0.8 * u[:, None] + 0.4 * u[None, :])[..., None], (size, size, 3)).copy()
    T = reference.drjit_backend.device.types("float64")
    tensor = T.Tensor(weights)

    def loss(image):
        return dr.sum(image * tensor, axis=None).array

    return loss, weights


def test_the_cameras_angles_turn_every_curve():
    """The yaw of a turned camera against central differences (the angles in degrees); the interior term
    alone has its sign wrong."""
    scene = turned_scene()
    loss, weights = ramp(20)
    check(scene, [("camera.yaw", 0)], steps=(0.2, 0.4), loss=loss, weights=weights)
    _, interior = reference.gradient(scene, loss, ["camera.yaw"], boundary=False)
    fd, _ = finite_difference(scene, "camera.yaw", 0, (0.2, 0.4), weights)
    assert interior["camera.yaw"] * fd < 0


@pytest.mark.slow
def test_the_cameras_angles_every_field():
    """The pitch and the position against central differences; the roll, a small residual of the ramp (a
    roll turns the image about its centre), against their mean over steps of 0.25 to 4 degrees (a point 10
    pixels out moves 0.04 to 0.7 pixels), whose values carry the lattice's noise, about 4 % from one step to
    the next (0.1035, 0.1012, 0.0937, 0.0973, 0.0991): within twice the mean's standard error (1.7 %
    measured, asserted under 2 %), so the smallest bias it would catch is about 3.5 %."""
    scene = turned_scene()
    loss, weights = ramp(20)
    check(scene, [("camera.pitch", 0)], steps=(0.2, 0.4), loss=loss, weights=weights)
    check(scene, [("camera.position", 1)], loss=loss, weights=weights)
    _, grads = reference.gradient(scene, loss, ["camera.roll"])
    values = [finite_difference(scene, "camera.roll", 0, (h,), weights)[0] for h in (0.25, 0.5, 1.0, 2.0, 4.0)]
    fd, error = float(np.mean(values)), float(np.std(values, ddof=1) / np.sqrt(len(values)))
    assert error < 0.02 * abs(fd), (values, error)  # a check that can fail
    assert abs(grads["camera.roll"] - fd) <= max(0.01 * abs(fd), 2 * error), (grads["camera.roll"], fd, error)


def test_the_cameras_angles_turn_every_curve_on_a_striped_sphere():
    """The turned scene with its front sphere striped: yaw and pitch against central differences, the
    bands' edges among the curves that move (their axis turns with the universe)."""
    striped = {**FRONT, "albedo": {"pattern": "stripes", "axis": [1.0, 0.3, 0.2], "count": 6, "low": 0.2,
                                   "high": 1.0}}
    scene = make_scene([striped, BACK], [LAMP, SUN],
                       camera={"resolution": [20, 20], "yaw": 2.0, "pitch": -3.0, "roll": 10.0},
                       render={"backend": "drjit", "samples": 64, "shadows": True})
    loss, weights = ramp(20)
    check(scene, [("camera.yaw", 0), ("camera.pitch", 0)], steps=(0.2, 0.4), loss=loss, weights=weights)


#: Striped spheres lit by their ambient weight alone: per case the sphere, its stripes' axis and count, the
#: camera's angles, and the angle differentiated. On the camera's axis a roll moves no silhouette, only the
#: bands; off it, a pitch moves both (a probe's scene, rounded).
AMBIENT_STRIPES = {"roll, on the axis": ((0.0, 0.0, 4.0), 1.0, (1.0, 0.3, 0.0), 5, {"roll": 10.0}, "camera.roll"),
                   "pitch, off the axis": ((-0.01, 0.24, 4.0), 0.81, (0.414, -0.899, 0.139), 6,
                                           {"roll": -28.5, "yaw": 1.7}, "camera.pitch")}


@pytest.mark.parametrize("precision, broken", [("float64", False), ("float32", False), ("float64", True)])
@pytest.mark.parametrize("case", sorted(AMBIENT_STRIPES))
def test_the_cameras_angles_turn_the_stripes_bands(case, precision, broken, monkeypatch):
    """A striped sphere lit by its ambient weight alone (:data:`AMBIENT_STRIPES`): the camera's angle turns
    the bands' axis with the universe. The gradient of ``sum(w I)``, ``w`` the image less that of the angle
    3 degrees larger (an L2 loss's weights there), against central differences (measured: 0.12 % and 0.07 %,
    in both precisions). With the axis held as a constant (negative control: the boundary term's axis
    without the camera's derivative) the roll's gradient is 0 and the pitch's 8.5 % off."""
    centre, radius, axis, count, angles, field = AMBIENT_STRIPES[case]
    striped = {"center": list(centre), "radius": radius, "ambient": 1.0, "lambert": 0.0, "specular": 0.0,
               "albedo": {"pattern": "stripes", "axis": list(axis), "count": count, "low": 0.2, "high": 1.0}}

    def turned(precision):
        return make_scene([striped], [], camera={"resolution": [20, 20], **angles},
                          render={"backend": "drjit", "samples": 64, "precision": precision})

    scene = turned("float64")
    weights = reference.render(scene).image - reference.render(perturbed(scene, field, 0, 3.0)).image
    fd, spread = finite_difference(scene, field, 0, (0.2, 0.4), weights)
    assert spread < 0.02 * abs(fd), (fd, spread)
    if broken:
        monkeypatch.setattr(reference.drjit_backend.gradients.Geometry, "axis",
                            lambda self, j, axis: tuple(float(a) for a in axis))
    tensor = reference.drjit_backend.device.types(precision).Tensor(weights.astype(precision))
    _, grads = reference.gradient(turned(precision), lambda image: dr.sum(image * tensor, axis=None).array, [field])
    if broken:
        assert abs(grads[field] - fd) > 0.05 * abs(fd), (grads[field], fd)
    else:
        assert abs(grads[field] - fd) <= max(0.01 * abs(fd), spread), (grads[field], fd, spread)


def test_the_boundary_term_through_the_culling_grids_is_the_unrolled_kernels():
    """Past :data:`~reference.drjit_backend.kernel.UNROLLED_SPHERES` spheres the render finds its hits
    through the culling grids and the boundary term's shading loops over every sphere: forced past it on a
    scene of three spheres and both kinds of light (the loops' labels in the launched kernels' code), every
    geometric field's gradient is the unrolled kernels' to 1e-12."""
    import re
    from unittest import mock

    from reference.drjit_backend import kernel

    third = {"center": [-0.6, 0.4, 5.0], "radius": 0.4, "albedo": [0.3, 0.7, 0.5]}
    scene = scene_of([FRONT, BACK, third], [SUN, LAMP], size=20, samples=4)
    fields = ["spheres[0].center", "spheres[0].radius", "spheres[2].center", "lights[0].direction",
              "lights[1].position"]
    _, unrolled = reference.gradient(scene, total, fields)
    was = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    try:
        with mock.patch.object(kernel, "UNROLLED_SPHERES", 0):
            _, culled = reference.gradient(scene, total, fields)
        code = "".join(k["ir"].getvalue() for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, was)
    assert re.search("footprint boxes", code) and re.search("every sphere", code)
    for field in fields:
        np.testing.assert_allclose(culled[field], unrolled[field], rtol=1e-12, atol=0)


def test_every_curves_points_are_its_own_nodes_whatever_its_light():
    """A curve's ``points_at``, which places its junctions and their stretches after its nodes are made, gives
    back its nodes at their angles: for every kind of curve, and for the shadow edges of each of two lights
    (each cast along its own light, not the last one's)."""
    from reference.camera import move_universe

    a = {"center": [-0.25, 0.0, 4.0], "radius": 0.6, "specular": 0.4,
         "albedo": [{"pattern": "stripes", "axis": [0.0, 1.0, 0.0], "count": 4}, 0.8, 0.6]}
    b = {"center": [0.3, 0.1, 4.3], "radius": 0.6}
    moved = move_universe(scene_of([a, b, BACK], [LAMP, SUN], size=16, samples=2))
    found = boundary.curves(moved, {0, 1, 2}, {0, 1})
    assert {curve.kind for curve in found} == {"silhouette", "intersection", "band", "terminator", "shadow"}
    assert {curve.light for curve in found if curve.kind == "shadow"} == {0, 1}
    on = {"intersection": slice(0, 2), "band": slice(0, 1), "terminator": slice(0, 1), "shadow": slice(1, 2)}
    for curve in found:
        points = curve.points_at(curve.phi)
        np.testing.assert_allclose(boundary.edges.project(points), curve.s, rtol=0, atol=1e-12,
                                   err_msg=f"{curve.kind} {curve.spheres} light {curve.light}")
        for k in curve.spheres[on.get(curve.kind, slice(0, 0))]:  # kept on the near side of the spheres it lies on
            sphere = moved.spheres[k]
            near = reference.equations.hit.hit_report(curve.s[:, 0], curve.s[:, 1], *sphere.center, sphere.radius)
            np.testing.assert_allclose(near, points[:, 2], rtol=1e-6, err_msg=f"{curve.kind} {curve.spheres}")


#: A scene whose near sphere's silhouette meets its own shadow's edge on the far sphere 0.006 pixels past the
#: edge between two pixels (output rows 10 and 11, column 11): the junction's stretch, a hundredth of a pixel
#: between it and the arcs' common end, crosses that edge (a scene of the random probes, its values as drawn).
STRADDLED = ({"center": [0.3805404596674564, 0.7300276077377577, 4.778905236869561], "radius": 0.91883776566386,
              "albedo": [0.76, 0.43, 0.2], "ambient": 0.1},
             {"center": [-0.32255804317299896, -0.2976223967450612, 7.512699817003208],
              "radius": 0.8681303519127264, "albedo": [0.58, 0.82, 0.22], "ambient": 0.1},
             {"direction": [0.25262995047101705, 0.6791317536505797, -0.6891720897631445]})


#: A specular sphere before a diffuse one, lit from the camera's side, whose terminator meets its silhouette
#: (a scene of the random probes, its positions as drawn).
SHINY = ({"center": [-0.32241417053740273, 0.5027611849508486, 3.9136217396079362], "radius": 0.8800804207725232,
          "albedo": [0.78, 0.35, 0.24], "ambient": 0.1, "specular": 0.5944598089253557},
         {"center": [0.0996250604486848, -0.5599003787114623, 5.446838558621542], "radius": 0.9354378388596162,
          "albedo": [0.54, 0.71, 0.97], "ambient": 0.1},
         {"direction": [-0.5516531672065972, 0.03963000353474302, -0.8331315898048558]})


def pixel_gradient(scene, pixel, field):
    """The gradient of one output pixel's sum of channels."""
    weights = np.zeros((*scene.camera.resolution, 3))
    weights[pixel] = 1
    tensor = dr.llvm.ad.TensorXf64(weights) if scene.render.precision == "float64" else dr.llvm.ad.TensorXf(weights)
    return reference.gradient(scene, lambda image: dr.sum(image * tensor, axis=None).array, [field])[1][field]


def default_and_finer(monkeypatch, values, factor, *settings):
    """``values()`` by the boundary term's default quadrature, and again with each of ``settings`` (names in
    :mod:`reference.drjit_backend.boundary`) ``factor`` times as large."""
    ours = values()
    for name in settings:
        monkeypatch.setattr(boundary, name, factor * getattr(boundary, name))
    return ours, values()


def assert_pixels_follow_the_edges(scene, field, component, pixels, within, spread, **quadrature):
    """Each of ``pixels``' gradient (one component of ``field``) within ``within`` of the derivative of its
    pixel integral by the edge-following reference (:func:`edge_difference`, at ``quadrature``), whose own
    spread is asked to be under ``spread`` of it."""
    for pixel in pixels:
        weights = np.zeros((*scene.camera.resolution, 3))
        weights[pixel] = 1
        ref, its_spread = edge_difference(scene, field, component, weights, **quadrature)
        assert its_spread < spread * abs(ref)
        ours = pixel_gradient(scene, pixel, field)[component]
        assert abs(ours / ref - 1) <= within, (pixel, ours, ref)


def test_a_junctions_stretch_across_a_pixels_edge_is_shared_by_both_pixels(monkeypatch):
    """Where the jump along a curve jumps (a junction), the stretch between the junction and the arcs' common
    end takes the other node's jump, in each pixel it crosses. Here it crosses a pixel's edge: each of the two
    pixels' derivatives within 0.5 % of the quadrature at 16 times the nodes (measured: 0.01 % and 0.12 %).
    Given whole to the pixel of its middle, the stretch moved 28 % of the smaller pixel's derivative to the
    other (0.0835 against 0.1160)."""
    near, far, light = STRADDLED
    scene = scene_of([near, far], [light], samples=16)
    ours, fine = default_and_finer(monkeypatch, lambda: [pixel_gradient(scene, pixel, "spheres[0].center")[1]
                                                         for pixel in ((10, 11), (11, 11))],
                                   16, "NODES_PER_PIXEL", "MIN_NODES")
    assert min(abs(value) for value in fine) > 0.1
    np.testing.assert_allclose(ours, fine, rtol=5e-3)


def test_a_junctions_stretch_across_a_pixels_edge_against_the_edge_following_reference():
    """The two pixels of :func:`test_a_junctions_stretch_across_a_pixels_edge_is_shared_by_both_pixels` within
    0.5 % of the derivative of their pixel integrals (edge-following, at twice its default nodes)."""
    near, far, light = STRADDLED
    assert_pixels_follow_the_edges(scene_of([near, far], [light], samples=16), "spheres[0].center", 1,
                                   ((10, 11), (11, 11)), 5e-3, 1e-3, rows=24, nodes=12)


def test_a_shadow_edge_is_cast_from_end_to_end():
    """The near sphere's shadow on the far one of :data:`STRADDLED` ends where the light's rays graze the far
    sphere: its span (:func:`boundary._spans`) reaches both ends, cast there and not a millionth of a radian
    past them, and its nodes run over nothing else."""
    from reference.camera import move_universe

    near, far, light = STRADDLED
    found = boundary.curves(move_universe(scene_of([near, far], [light], samples=2)), {0}, set())
    (shadow,) = [curve for curve in found if curve.kind == "shadow"]
    spec = shadow.points_at.__self__
    a, b = spec.span
    assert 0 < b - a < 2 * np.pi
    circle = spec.circle + (np.array([a, b, a - 1e-6, b + 1e-6]),)
    cast = np.isfinite(boundary.edges.cast_from_light(boundary.edges.circle_points(*circle), *spec.cast))
    assert cast.all(axis=1).tolist() == [True, True, False, False]
    assert np.all(np.isfinite(shadow.s)) and len(shadow.phi) == boundary.MIN_NODES


#: A small sphere that meets the large one behind it, its shadow on it cast from two stretches of its
#: terminator (the rest lies inside the large sphere); a scene of the random probes, its positions as drawn.
MEETING = ({"center": [0.08848385710377504, 0.006300186936884777, 5.569346582045261], "radius": 0.4220586509332273,
            "albedo": [0.6, 0.5, 0.4], "ambient": 0.1},
           {"center": [0.7824188190011583, 0.5511278849453789, 8.954439801846123], "radius": 3.386325344760236,
            "albedo": [0.58, 0.76, 0.29], "ambient": 0.1},
           {"direction": [-0.5234447106632222, 0.6750861319429323, -0.5198695503075991]})


#: Two spheres that meet before a large one, under two lights: where the front sphere's silhouette passes over
#: the second's, its background is the large sphere for less than a node's arc (a scene of the random probes).
TRIPLE = ({"center": [0.19274336796515235, 0.3158171113360575, 4.688813515585713], "radius": 0.5179352702761675,
           "albedo": [0.83, 0.88, 0.64], "ambient": 0.1},
          {"center": [0.4281782594879193, 0.002599887730782291, 5.002944881463078], "radius": 0.5381426016303359,
           "albedo": [{"pattern": "stripes", "axis": [0.1484913188934188, 0.2276074629798175, 0.9623643649934176],
                       "count": 3}, 0.6, 0.4], "ambient": 0.1},
          {"center": [0.8172423621773839, -0.06533677498982882, 10.901863294366194], "radius": 3.1463404750987776,
           "albedo": [0.83, 0.49, 0.67], "ambient": 0.1},
          [{"direction": [0.6160971920827205, -0.49567450229922205, -0.6121527894882175]},
           {"direction": [-0.47394654254293295, -0.2656471895237186, -0.8395273941389582]}])


#: Three spheres under two lights, the first meeting the third: along the first one's silhouette its
#: background is the third sphere near that one's own silhouette for two nodes, between two junctions (a scene
#: of the random probes, its values as drawn).
NARROWED = ([{"center": [-0.1935095401817816, -0.0753834177430951, 5.453775922216633], "radius": 0.3649268499142267,
              "albedo": [0.80010557148974, 0.3141316897497458, 0.43657336427614213], "ambient": 0.1},
             {"center": [0.4996103050312083, 0.1016215133113646, 4.829312027853079], "radius": 0.5862286967771462,
              "albedo": [0.2136234775623409, 0.7581795100388002, 0.8305286319171796], "ambient": 0.1,
              "specular": 0.308475938388426},
             {"center": [-0.5772619560402892, -0.2856992783451204, 5.709698799650159], "radius": 0.4205121351610717,
              "albedo": [0.8840081335713046, 0.3936375794880176, 0.6784570857649256], "ambient": 0.1,
              "specular": 0.2879357305836676}],
            [{"direction": [0.9026914433566569, 0.38849270214023524, -0.18499075240253002]},
             {"direction": [0.6013648030673046, 0.4704309079721748, -0.6457980601211939]}])


def probe_scene(spheres, lights):
    """A scene of the self-convergence probe: 20 x 20 pixels, 4^2 samples, shadows on, specular exponent 20."""
    return make_scene(spheres, lights, camera={"resolution": [20, 20], "specular_exponent": 20.0},
                      render={"backend": "drjit", "samples": 4, "shadows": True})


@pytest.mark.parametrize("case", ["shadow edge's end", "two stretches of a shadow", "terminator at the silhouette",
                                  "two junctions in a node's arcs", "a feature a few nodes wide"])
def test_where_a_curve_ends_each_pixel_converges_with_the_nodes(case, monkeypatch):
    """A pixel's derivative where a curve ends, within 1e-4 of the quadrature at 16 times the nodes (1e-3 where
    two junctions meet: measured, 2.7e-4).

    A shadow edge that ends on the receiver's terminator (:data:`STRADDLED`): over the whole circle, the node
    whose arc passed the end was dropped and the curve past the last node's arc left out, 5.5 % of the pixel.
    A blocker that meets its receiver (:data:`MEETING`) casts its shadow from two stretches of its terminator,
    each a curve of its own from end to end (before, 4.4 % of the pixel).
    A terminator that meets a specular sphere's silhouette (:data:`SHINY`, its exponent 60): its last node
    lay a millionth of a pixel inside the silhouette, and its jump was the silhouette's, 3 % of the pixel.
    A silhouette whose background is another sphere for less than a node's arcs (:data:`TRIPLE`): one node
    alone saw it, its jump unlike either neighbour's, and neither junction was found (1.9 % of the pixel).
    A silhouette whose background is, for two nodes, a sphere near its own silhouette (:data:`NARROWED`):
    the jump changed steeply over three pairs, none 3 times either neighbour's, and neither junction was
    found (1 % of the pixel; now 7e-5, within 2e-4)."""
    near, far, light = STRADDLED
    scene, pixels = {
        "shadow edge's end": (scene_of([near, far], [light], samples=16), [(10, 9)]),
        "two stretches of a shadow": (scene_of(list(MEETING[:2]), [MEETING[2]], samples=16), [(7, 7)]),
        "two junctions in a node's arcs": (scene_of(list(TRIPLE[:3]), TRIPLE[3], samples=16), [(12, 11)]),
        "a feature a few nodes wide": (probe_scene(*NARROWED), [(11, 10)]),
        "terminator at the silhouette": (make_scene(
            list(SHINY[:2]), [SHINY[2]], camera={"resolution": [24, 24], "specular_exponent": 60.0},
            render={"backend": "drjit", "samples": 16, "shadows": True}), [(13, 9), (11, 20)])}[case]
    if case == "two stretches of a shadow":
        from reference.camera import move_universe

        spans = [curve.points_at.__self__.span for curve in boundary.curves(move_universe(scene), {0}, set())
                 if curve.kind == "shadow"]
        assert len(spans) == 2 and all(0 < b - a < np.pi for a, b in spans)
    ours, fine = default_and_finer(monkeypatch, lambda: [pixel_gradient(scene, pixel, "spheres[0].center")[1]
                                                         for pixel in pixels], 16, "NODES_PER_PIXEL", "MIN_NODES")
    assert min(abs(value) for value in fine) > 0.1
    np.testing.assert_allclose(ours, fine, rtol={"two junctions in a node's arcs": 1e-3,
                                                 "a feature a few nodes wide": 2e-4}.get(case, 1e-4))



#: A striped sphere between a sphere in front and a large one behind, its bands' edges crossing its rim (a scene
#: of the random probes, its values as drawn).
RIMMED = ([{"center": [0.01657676014553583, 0.1411233115706383, 5.0037984071890715], "radius": 0.5259352359061228,
            "albedo": [0.5671742895833272, 0.2027808583450968, 0.7238628616277942], "ambient": 0.1},
           {"center": [-0.11578771547108699, 0.6912607994600596, 6.046837180310371], "radius": 0.6156209439347411,
            "albedo": [{"pattern": "stripes", "axis": [-0.7016727661345279, 0.04704386943743854, 0.7109445854730685],
                        "count": 5}, 0.3067736064318132, 0.8309957878374121], "ambient": 0.1},
           {"center": [0.07289595071158605, 0.0223173374833463, 9.669495516027077], "radius": 3.7429090030398706,
            "albedo": [0.5, 0.7, 0.6], "ambient": 0.1}],
          [{"direction": [0.12554725778756712, -0.9309689133202532, -0.3428334413287728]}])


@pytest.mark.slow
def test_curves_that_end_at_a_rim_against_the_edge_following_reference(monkeypatch):
    """:data:`TRIPLE` at 64^2 samples, the ramp's loss: the circle where its first two spheres meet, the
    second's band edge and the shadow edges cast on both end where they cross a rim. The second sphere's
    centre in ``y`` and its radius within 0.5 % of the edge-following reference, central differences of the
    pixel integrals (measured: 8e-5 and 4e-5). With the jumps' sides at the whole
    :data:`~reference.drjit_backend.boundary.SIDE` up to the rims (a negative control, as before
    :func:`~reference.drjit_backend.boundary.sides`) they were 1.5 % and 0.8 % off."""
    scene = probe_scene(list(TRIPLE[:3]), TRIPLE[3])
    scene = replace(scene, render=replace(scene.render, samples=64))
    loss, weights = ramp(20)
    fields = [("spheres[1].center", 1), ("spheres[1].radius", 0)]
    exact = [edge_difference(scene, field, component, weights)[0] for field, component in fields]

    def ours():
        _, grads = reference.gradient(scene, loss, [field for field, _ in fields])
        return np.array([np.atleast_1d(grads[field])[component] for field, component in fields])

    np.testing.assert_allclose(ours(), exact, rtol=5e-3)
    monkeypatch.setattr(boundary, "sides", lambda curve, s, normal, side, spheres: np.full(len(s), float(side)))
    assert np.all(np.abs(ours() / exact - 1) > 5e-3)


@pytest.mark.slow
def test_where_a_silhouette_passes_into_a_sphere_it_meets_against_the_edge_following_reference(monkeypatch):
    """:data:`RIMMED` at 64^2 samples, the ramp's loss: the striped sphere's radius within 0.2 % of the
    edge-following reference (measured: 3.5e-4), its centre in ``y`` and ``z`` within 0.5 % (1.7e-3, 1.3e-3),
    the reference's own spread under 1e-6 of them (measured: 1e-10). With a silhouette's sphere side judged
    at the side's ray (a negative control, as before :func:`boundary._tangent_side`) the radius was 1.3 %
    off. The reference's lines were not cut where a shadow edge ends at a graze
    (:func:`validation.edge_gradients._ends`): its spread here was then 7.6 % of the radius (a second control)."""
    from validation import edge_gradients

    scene = probe_scene(*RIMMED)
    scene = replace(scene, render=replace(scene.render, samples=64))
    loss, weights = ramp(20)
    fields = [("spheres[1].radius", 0), ("spheres[1].center", 1), ("spheres[1].center", 2)]
    exact = [edge_difference(scene, field, component, weights) for field, component in fields]
    assert all(spread <= 1e-6 * abs(value) for value, spread in exact), exact

    def ours():
        _, grads = reference.gradient(scene, loss, sorted({field for field, _ in fields}))
        return np.array([np.atleast_1d(grads[field])[component] for field, component in fields])

    error = np.abs(ours() / [value for value, _ in exact] - 1)
    assert np.all(error <= [2e-3, 5e-3, 5e-3]), error
    monkeypatch.setattr(boundary, "_tangent_side", lambda front, z, rim, owner: front[:len(rim)])
    assert abs(ours()[0] / exact[0][0] - 1) > 5e-3
    monkeypatch.setattr(edge_gradients, "_ends", lambda v, phi, cast: (np.zeros(0), np.zeros(0)))
    value, spread = edge_difference(scene, "spheres[1].radius", 0, weights)
    assert spread > 1e-2 * abs(value), (value, spread)


@pytest.mark.parametrize("broken", [False, True])
def test_a_bands_edge_meets_the_silhouette_where_it_crosses_the_rim(broken, monkeypatch):
    """Where a stripe band's edge crosses a sphere's rim, its image is tangent to the silhouette: just inside
    the silhouette the band is the other one for a stretch that goes as the square root of the distance.
    The silhouette's jump on its sphere's side is the shading at the tangency point itself
    (:func:`boundary.jumps`, at the nodes and in the junctions' search), and each junction lies where
    the band's circle meets the rim's (in closed form, :func:`reference.equations.edges.circles_meet`): within
    1e-4 of a pixel at every such point that is seen (measured: 2.5e-5; a junction's search places it to a
    256th of a node's arc, 2.4e-4 of a pixel). Shaded at the sides' distance instead (a negative control),
    the junctions lay 2e-3 to 1.3e-2 of a pixel from them, and a pixel's derivative was 1 % off."""
    from reference.camera import move_universe
    from reference.drjit_backend.device import types
    from reference.drjit_backend.gradients import Parameters
    from reference.equations import edges, hit

    if broken:  # at the nodes and in the junctions' search
        monkeypatch.setattr(boundary, "jumps", lambda radiance, silhouette: radiance[:len(silhouette)]
                            - radiance[len(silhouette):2 * len(silhouette)])
    scene = probe_scene(*RIMMED)
    moved = move_universe(scene)
    T64 = types("float64")
    _, fixed = Parameters(scene, ["spheres[1].radius"], T64).camera_space(moved, T64)
    shading = boundary.Shading(moved)
    found = boundary.boundary_points(moved, fixed, T64, {1}, set(), 4)
    found = boundary.place_junctions(boundary.shade_boundary(found, shading, T64), shading, T64)
    (index, curve), = [(c, curve) for c, curve in enumerate(found.curves) if curve.kind == "silhouette"]
    junctions = edges.project(curve.points_at(found.junctions[index]))
    sphere, pixel = moved.spheres[1], np.sqrt(edges.pixel_area(moved.camera))
    middle, _, normal = edges.tangency_circle((0.0, 0.0, 0.0), sphere.center, sphere.radius)
    distances = []
    for u in edges.band_edges(sphere.albedo[0].count):
        circle = edges.band_circle(np.asarray(sphere.center), sphere.radius, sphere.albedo[0].axis, u)
        for point in edges.circles_meet(sphere.center, sphere.radius, (circle[0], circle[2]), (middle, normal)):
            s = point[:2] / point[2]
            hidden = any(hit.hit_report(*s, *other.center, other.radius) < point[2]
                         for other in (moved.spheres[0], moved.spheres[2]))
            if np.all(np.isfinite(point)) and not hidden and np.abs(s).max() < 10 * pixel:  # seen, in the image
                distances.append(np.linalg.norm(junctions - s, axis=1).min() / pixel)
    assert len(distances) == 5
    if broken:
        assert max(distances) > 1e-3, distances
    else:
        assert max(distances) <= 1e-4, distances


def test_where_a_silhouette_passes_into_a_sphere_it_meets_a_pixel_converges_with_the_nodes(monkeypatch):
    """Where the striped sphere of :data:`RIMMED` meets the large one, its silhouette passes inside it: a
    pixel's derivative in the radius there within 1e-3 of 16 times the nodes (measured: 2.8e-5, 4.5e-4 before
    :func:`boundary._tangent_side`). This pixel was once the test of what lies between two nodes (a stretch
    whose jump is neither's: left out, 0.7 % off). Since a silhouette's side is judged seen at its tangency
    point, the place where it passes inside lies where the circle of the two spheres crosses the rim, and
    no such stretch is left here (:data:`SLIVER` is that test, :func:`boundary._by_cuts`)."""
    scene = probe_scene(*RIMMED)
    ours, fine = default_and_finer(monkeypatch, lambda: pixel_gradient(scene, (12, 11), "spheres[1].radius"), 16,
                                   "NODES_PER_PIXEL", "MIN_NODES")
    assert abs(fine) > 1
    assert abs(ours / fine - 1) <= 1e-3, (ours, fine)


#: Sphere 1 meets sphere 0 near a point of both rims: where sphere 0's silhouette comes out of sphere 1, its
#: background is sphere 1, lit near its own silhouette, for a few thousandths of a pixel between two nodes,
#: then the large sphere. Found by a search of scenes built about a point on both rims, moved by 1e-3.
SLIVER = ([{"center": [0.0, 0.0, 5.0], "radius": 0.6, "albedo": [0.7, 0.5, 0.4], "ambient": 0.1},
           {"center": [1.0223, 0.1334, 4.8958], "radius": 0.6196, "albedo": [0.3, 0.8, 0.6], "ambient": 0.3},
           {"center": [0.0, 0.0, 10.0], "radius": 3.5, "albedo": [0.5, 0.7, 0.6], "ambient": 0.05}],
          [{"direction": [0.315, 0.693, -0.648]}])


@pytest.mark.parametrize("broken", [False, True])
def test_a_stretch_between_two_nodes_whose_jump_is_neither_nodes_is_integrated_by_the_cuts(broken, monkeypatch):
    """:data:`SLIVER`'s pixel where sphere 0's silhouette comes out of sphere 1: its derivative in sphere 0's
    radius within 2e-4 of 16 times the nodes (measured: 7.4e-5), which see the stretch whose background is
    sphere 1. The junction's interval is integrated by its search's cuts (:func:`boundary._by_cuts`); by the
    two nodes alone (a negative control) the pixel is 7.3e-3 off."""
    if broken:
        monkeypatch.setattr(boundary, "_by_cuts", lambda *args: None)
    assert_pixel_converges(monkeypatch, probe_scene(*SLIVER), (8, 11), "spheres[0].radius", broken, 3e-3)


#: A specular sphere before another: where its silhouette's background passes from one to the other, the
#: second's radiance turns steeply beside the junction, a hundredth of a pixel from a pixel's edge (a scene
#: of a probe of random clutter; with its values rounded to 4 places the pixel is 5.9e-4 off, not yet traced).
STEEP = ([{"center": [-0.08534983885875136, -0.036759963712620136, 6.653564594854339], "radius": 0.39249629897830596,
           "albedo": [0.21502471339403398, 0.7783563427398157, 0.24329285476150095], "ambient": 0.027897597798668506},
          {"center": [-0.16214579722074496, -0.3678211583808043, 5.160191719515584], "radius": 0.40263770175107805,
           "albedo": [0.8121088410097312, 0.493127112119828, 0.2574315042109354], "ambient": 0.27804156070757585,
           "specular": 0.26790449602785343},
          {"center": [-0.03406675883573573, -0.4079110343108838, 5.895256576608276], "radius": 0.5273727059927096,
           "albedo": [0.2224569440327076, 0.7651959467289062, 0.750756332657649], "ambient": 0.2745924805845925},
          {"center": [0.0, 0.0, 11.0], "radius": 4.0,
           "albedo": [0.5, 0.7, 0.6], "ambient": 0.05}],
         [{"direction": [0.12776591506973936, -0.4326845347348335, -0.8924460568279143]}])


@pytest.mark.parametrize("broken", [False, True])
def test_a_jump_that_turns_steeply_beside_a_junction_is_integrated_by_the_cuts(broken, monkeypatch):
    """:data:`STEEP`'s pixel where the junction lies: its derivative in sphere 1's radius within 2e-4 of 16
    times the nodes (measured: 6.5e-5). Before :func:`boundary._by_cuts` the stretch between the junction and
    the arcs' common end took the next node's jump, and the pixel was 0.33 % off 32 times the nodes (its parts
    cancel: the silhouette's part alone was 2.5e-4 off); by the two nodes alone (a negative control), 3.4 %."""
    if broken:
        monkeypatch.setattr(boundary, "_by_cuts", lambda *args: None)
    assert_pixel_converges(monkeypatch, probe_scene(*STEEP), (11, 7), "spheres[1].radius", broken, 5e-3)


def assert_pixel_converges(monkeypatch, scene, pixel, field, broken: bool, off: float):
    """A pixel's derivative in ``field`` within 2e-4 of 16 times the nodes (:func:`default_and_finer`), or
    ``broken`` (a negative control), more than ``off`` from it."""
    ours, fine = default_and_finer(monkeypatch, lambda: pixel_gradient(scene, pixel, field), 16, "NODES_PER_PIXEL",
                                   "MIN_NODES")
    assert abs(fine) > 0.1
    error = abs(ours / fine - 1)
    assert error > off if broken else error <= 2e-4, (ours, fine)


#: A point light behind two spheres that meet: sphere 0's shadow on sphere 1 runs from sphere 1's rim to its
#: terminator, a fifth of a pixel, over 0.006 rad of sphere 0's terminator circle.
BRIEF = ([{"center": [0.0, 0.0, 5.0], "radius": 0.5589, "albedo": [0.5, 0.65, 0.34], "ambient": 0.1},
          {"center": [0.6109, 0.1713, 4.9746], "radius": 0.6736, "albedo": [0.4, 0.65, 0.42], "ambient": 0.3},
          {"center": [0.0, 0.0, 10.0], "radius": 3.5, "albedo": [0.5, 0.7, 0.6], "ambient": 0.05}],
         [{"position": [-1.577, -0.59, 6.388]}])


@pytest.mark.parametrize("broken", [False, True])
def test_a_curve_drawn_between_two_points_of_the_sketch_has_nodes_of_its_own(broken, monkeypatch):
    """:data:`BRIEF`'s pixel where the short shadow edge lies: its derivative in sphere 1's radius within 2e-4
    of 16 times the nodes (measured: 5.3e-5). With the sketch at 256 points (a negative control), the stretch
    lay between two of them, the curve kept 2 of the whole circle's nodes, and the pixel was 1.4 % off."""
    if broken:
        monkeypatch.setattr(boundary, "SKETCH", 256)
    assert_pixel_converges(monkeypatch, probe_scene(*BRIEF), (7, 7), "spheres[1].radius", broken, 5e-3)


def test_a_run_of_steep_pairs_is_taken_whole(monkeypatch):
    """The junctions at either end of a feature a few nodes wide (:data:`NARROWED`) are found only as a run
    (:data:`boundary.NARROW`): with runs of two pairs at most (a negative control), the pixel of
    :func:`test_where_a_curve_ends_each_pixel_converges_with_the_nodes` is off by more than 0.5 % of 16 times
    the nodes (measured: 1 %)."""
    scene = probe_scene(*NARROWED)
    monkeypatch.setattr(boundary, "NARROW", 2)
    ours, fine = default_and_finer(monkeypatch, lambda: pixel_gradient(scene, (11, 10), "spheres[0].center")[1], 16,
                                   "NODES_PER_PIXEL", "MIN_NODES")
    assert abs(ours / fine - 1) > 5e-3, (ours, fine)


@pytest.mark.slow
def test_a_terminator_at_the_silhouette_against_the_edge_following_reference():
    """The two pixels of the terminator case of :func:`test_where_a_curve_ends_each_pixel_converges_with_the_nodes`
    at 64^2 samples (its highlight is under a pixel wide: at 16^2 the interior term is 0.2 % off) within 0.1 % of
    the derivative of the pixel integrals (edge-following, at four times its default nodes)."""
    scene = make_scene(list(SHINY[:2]), [SHINY[2]], camera={"resolution": [24, 24], "specular_exponent": 60.0},
                       render={"backend": "drjit", "samples": 64, "shadows": True})
    assert_pixels_follow_the_edges(scene, "spheres[0].center", 1, ((13, 9), (11, 20)), 1e-3, 1e-4, rows=48, nodes=24)


@pytest.mark.parametrize("case", ["shadow across the window", "two silhouettes cross", "a terminator across a column"])
def test_the_silhouette_correction_converges_where_its_window_is_shadowed_or_hidden(case, monkeypatch):
    """The correction's pieces are cut where a shadow edge that another sphere casts crosses a line (its
    nodes' chords, :func:`boundary._crossings`), and its lines where that edge turns, ends or passes behind
    a silhouette (:func:`boundary._turns`) and where another sphere's silhouette turns or crosses this one's
    (:func:`boundary._crossing_silhouettes`): within 1e-2 of four times its nodes along and across the lines
    (measured: 3e-3 and 4e-5 on the first, 7e-6 on the second). Uncut, Gauss-Legendre summed the jump of
    ``dL/dz`` at the shadow's edge and the square root where a hiding silhouette turns: the far sphere of
    :data:`STRADDLED` moved along x had a pixel 10 % off and one at a tenth of its value (-0.0086 against
    -0.076); the radius of the second of two spheres that meet, 6e-4, a value that swung with the nodes.
    The lines are also cut where a kink's circle crosses a pixel's column (:func:`boundary._traces`): a
    terminator a pixel inside the front sphere of :data:`TRIPLE` entering a pixel's piece of the lines left
    its derivative 12 % off in y (measured now: 1e-4)."""
    near, far, light = STRADDLED
    a = {"center": [-0.25, 0.0, 4.0], "radius": 0.6, "albedo": [0.9, 0.4, 0.2], "ambient": 0.2}
    b = {"center": [0.3, 0.1, 4.3], "radius": 0.6, "albedo": [0.2, 0.5, 0.9], "ambient": 0.2}
    if case == "shadow across the window":
        scene = scene_of([near, far], [light], samples=16)
        values = lambda: [pixel_gradient(scene, pixel, "spheres[1].center")[0] for pixel in ((10, 10), (10, 11))]
        rtol = 1e-2
    elif case == "two silhouettes cross":
        scene = scene_of([a, b], [SUN], size=16, samples=4, shadows=False)
        values = lambda: [reference.gradient(scene, total, ["spheres[1].radius"])[1]["spheres[1].radius"]]
        rtol = 1e-4
    else:
        scene = scene_of(list(TRIPLE[:3]), TRIPLE[3], samples=16)
        values = lambda: pixel_gradient(scene, (8, 12), "spheres[0].center")
        rtol = 1e-3
    ours, fine = default_and_finer(monkeypatch, values, 4, "GAUSS", "GAUSS_Y")
    assert min(abs(value) for value in fine) > 0.05
    np.testing.assert_allclose(ours, fine, rtol=rtol)


def test_a_shadow_across_the_window_against_the_edge_following_reference():
    """The two pixels of the first case of
    :func:`test_the_silhouette_correction_converges_where_its_window_is_shadowed_or_hidden` at 64^2 samples
    within 1 % of the derivative of their pixel integrals (edge-following, at four times its default nodes)."""
    near, far, light = STRADDLED
    assert_pixels_follow_the_edges(scene_of([near, far], [light], samples=64), "spheres[1].center", 0,
                                   ((10, 10), (10, 11)), 1e-2, 1e-3, rows=48, nodes=24)


def nudged(shading, s, T64, nudge):
    """The kernel's radiance at the rays ``s`` shaded at ``z + nudge z``
    (:func:`reference.drjit_backend.kernel.radiance_at`, as :meth:`boundary.Shading.kernel_derivatives` takes it),
    scaled as :meth:`boundary.Shading.kernel_at`'s; and the hits' ``z``, as found."""
    from reference.drjit_backend.device import aligned
    from reference.drjit_backend.kernel import radiance_at

    radiance, z, _ = radiance_at(shading.kernel_values(T64), *(aligned(T64.Float, v) for v in (s[:, 0], s[:, 1], nudge)))
    return np.stack([c.numpy() for c in radiance], axis=1) * shading.scale, z.numpy()


def test_the_derivative_in_z_takes_the_smooth_side_of_a_band_edge():
    """The correction's derivative of the radiance in ``z`` at points on a stripe band's edge: their central
    difference (1e-7 of the depth either side) straddles the edge, where the albedo jumps, and is the jump
    over twice the step, some 10^6; :func:`boundary.z_derivative` (in the kernel,
    :meth:`boundary.Shading.kernel_derivatives`) takes the one-sided difference on the smooth side, within 1e-3
    of the derivative a hundredth of a degree inside the band. (A point a hundred-thousandth of a pixel from
    an edge, among a window's Gauss nodes, moved one pixel's correction ten times over.)"""
    from reference.camera import move_universe
    from reference.drjit_backend.device import types

    sphere = {"center": [0.0, 0.0, 4.0], "radius": 1.0, "ambient": 0.1,
              "albedo": [{"pattern": "stripes", "axis": [0.0, 1.0, 0.0], "count": 4}, 0.6, 0.4]}
    shading = boundary.Shading(move_universe(scene_of([sphere], [SUN], size=8, samples=1)))
    T64 = types("float64", None)

    def derivative(u, central=False):
        """At the points of normal ``(x, u, -sqrt(1 - x^2 - u^2))``, x = -0.3 .. 0.3."""
        x = np.linspace(-0.3, 0.3, 7)
        point = np.stack([x, np.full(7, u), 4.0 - np.sqrt(1 - x * x - u * u)], axis=1)
        s = point[:, :2] / point[:, 2:]
        if not central:
            return shading.kernel_derivatives(s, T64)[0]
        radiance, z = nudged(shading, np.concatenate([s] * 3), T64, np.repeat([1e-7, -1e-7, 0.0], 7))
        plus, minus, _ = np.split(radiance, 3)
        return (plus - minus) / (2e-7 * z[:7])[:, None]

    edge = 0.5  # n.axis at a band's end
    central, ours = derivative(edge, central=True), derivative(edge)
    inside = np.where(np.abs(derivative(edge + 2e-4) - ours).sum(axis=1, keepdims=True)
                      < np.abs(derivative(edge - 2e-4) - ours).sum(axis=1, keepdims=True),
                      derivative(edge + 2e-4), derivative(edge - 2e-4))
    assert np.abs(central).max() > 1e5  # the edge is straddled
    np.testing.assert_allclose(ours, inside, rtol=1e-3, atol=1e-3 * np.abs(inside).max())


def test_a_hidden_sphere_has_no_gradient():
    """A sphere wholly behind a nearer one, and its shadow edge, are not seen: every derivative of its centre and
    radius is 0 (the jump across a hidden curve is the hiding sphere's radiance minus itself, which at the
    sides' distance was 1e-6 and not 0), while the sphere in front has its own."""
    front = {"center": [0.02, 0.76, 3.86], "radius": 0.89, "albedo": [0.6, 0.5, 0.4], "ambient": 0.1}
    hidden = {"center": [0.07, 0.64, 5.65], "radius": 0.74, "albedo": [0.3, 0.8, 0.5], "ambient": 0.1}
    scene = scene_of([front, hidden], [{"direction": [-0.47, 0.79, -0.4]}], samples=4)
    weights = dr.llvm.ad.TensorXf64(np.random.default_rng(4).uniform(0, 1, (24, 24, 3)))
    _, grads = reference.gradient(scene, lambda image: dr.sum(image * weights, axis=None).array,
                                  ["spheres[0].center", "spheres[1].center", "spheres[1].radius"])
    assert np.all(grads["spheres[1].center"] == 0) and grads["spheres[1].radius"] == 0
    assert np.all(np.abs(grads["spheres[0].center"]) > 1e-3)


@pytest.mark.parametrize("case", ["sun and stripes", "lamp and specular", "culled"])
def test_the_kernels_shading_at_the_curves_is_numpys(case, rng):
    """The jumps and the silhouette correction's derivatives come from the kernel's nearest hits and shading
    (:meth:`boundary.Shading.kernel_at`): at the rays on either side of every curve, and at random rays,
    its hits are the NumPy backend's, bit for bit, and its radiance NumPy's to 1e-12 (shadows on; past 12
    spheres the kernel's loop over every sphere and its shadow grids); so is its radiance nudged in ``z`` and
    at hits it is given (``forced``, as a silhouette's side is shaded at its tangency points)."""
    from reference.camera import move_universe
    from reference.drjit_backend.device import types
    from reference.drjit_backend.gradients import Parameters

    striped = {**BACK, "albedo": [{"pattern": "stripes", "axis": [0.0, 1.0, 0.0], "count": 6}, 0.8, 0.6]}
    spheres, lights = {"sun and stripes": ([FRONT, striped], [SUN]),
                       "lamp and specular": ([{**FRONT, "specular": 0.4}, BACK], [LAMP, SUN]),
                       "culled": ([FRONT, BACK] + [{"center": [-1.5 + 0.25 * k, 1.2, 6.0 + 0.3 * k], "radius": 0.2}
                                                   for k in range(13)], [SUN])}[case]
    scene = scene_of(spheres, lights, size=16, samples=2)
    moved = move_universe(scene)
    T64 = types("float64")
    _, fixed = Parameters(scene, ["spheres[0].center"], T64).camera_space(moved, T64)
    found = boundary.boundary_points(moved, fixed, T64, {0, 1}, set(range(len(lights))), 2)
    shading = boundary.Shading(moved)
    s = np.concatenate([boundary.jump_points(curve.s, normal, found.side, np.full(len(curve.s), np.nan),
                                             np.full(len(curve.s), -1))[0]
                        for curve, (_, _, normal) in zip(found.curves, found.normals)]
                       + [rng.uniform(-0.3, 0.3, (500, 2))])
    z, ids = shading.front(s)
    assert {-1, 0, 1} <= set(ids.tolist())
    kernel, kernel_z, kernel_ids = shading.kernel_at(s, T64)
    np.testing.assert_array_equal(kernel_ids, ids)
    np.testing.assert_array_equal(kernel_z, z)
    numpy = shading.on(s, z, ids)
    assert np.abs(numpy).max() > 0.1
    np.testing.assert_allclose(kernel, numpy, rtol=0, atol=1e-12)
    # the correction's central differences in z: shaded at z + nudge z, the hit's z returned as found
    nudge = np.resize([1e-7, -1e-7, 0.0], len(s))
    shaded, nudged_z = nudged(shading, s, T64, nudge)
    np.testing.assert_array_equal(nudged_z, z)
    hit_z = np.where(ids >= 0, z, 0.0)
    np.testing.assert_allclose(shaded, shading.on(s, np.where(ids >= 0, hit_z + nudge * hit_z, z), ids), rtol=0,
                               atol=1e-12)
    # forced hits (a silhouette's side at its tangency points): the rays that meet the second sphere, shaded
    # on it wherever it lies behind the first, the hits returned as found
    from reference.equations.hit import hit_report

    behind = hit_report(s[:, 0], s[:, 1], *moved.spheres[1].center, moved.spheres[1].radius)
    met = np.isfinite(behind)
    assert met.sum() > 10 and (ids[met] == 0).any()
    forced, forced_z, forced_ids = shading.kernel_at(s, T64, forced=(np.where(met, behind, 0.0), np.where(met, 1, -1)))
    np.testing.assert_array_equal(forced_ids, ids)
    np.testing.assert_array_equal(forced_z, z)
    np.testing.assert_allclose(forced[met], shading.on(s[met], behind[met], np.ones(met.sum(), np.int64)), rtol=0,
                               atol=1e-12)
    np.testing.assert_array_equal(forced[~met], kernel[~met])


def test_many_spheres_through_the_culled_kernel():
    """Past 12 spheres the kernel culls by its grids (and the shadows by the light's grid): 14 spheres more,
    out of the view and away from the light, leave the image and every gradient as they were with the two
    spheres alone (unrolled), whose gradients the other tests check against finite differences."""
    fields = ["spheres[0].center", "spheres[0].radius", "spheres[1].radius", "lights[0].direction"]
    far = [{"center": [30.0 + 3 * k, -20.0, 40.0 + k], "radius": 1.0} for k in range(14)]
    few, many = (scene_of([FRONT, BACK, *extra], [SUN], size=16, samples=8) for extra in ((), far))
    np.testing.assert_array_equal(reference.render(many).image, reference.render(few).image)
    _, alone = reference.gradient(few, total, fields)
    _, culled = reference.gradient(many, total, fields)
    for field in fields:
        np.testing.assert_allclose(culled[field], alone[field], rtol=1e-9)
        assert np.all(np.asarray(alone[field]) != 0)


def test_the_stable_numerics_give_the_reports_gradient():
    """The silhouette correction shades in the report's numerics whatever the scene's: with
    ``numerics = "stable"`` its points take a shading call of their own (the jumps the scene's), and the
    gradient is the report numerics' to 2e-8 (measured: 4e-9): but for roundings, and for the normal at a
    silhouette's tangency points, where its sphere's side is shaded (:func:`boundary.jumps`), which the
    stable numerics take from the ray alone through the square root of a discriminant that is 0 there, to
    some ``sqrt(eps)``, 1e-8 of the jump."""
    fields = ["spheres[0].center", "spheres[0].radius", "lights[0].direction"]
    grads = {numerics: reference.gradient(scene_of([FRONT, BACK], [SUN], size=16, samples=4, numerics=numerics),
                                          total, fields)[1] for numerics in ("report", "stable")}
    for field in fields:
        np.testing.assert_allclose(grads["stable"][field], grads["report"][field], rtol=2e-8)


def test_float32_gives_float64s_gradient():
    """The boundary term is computed in float64 whatever the precision; the interior term in the scene's."""
    grads = {}
    for precision in ("float64", "float32"):
        _, grads[precision] = reference.gradient(scene_of([FRONT, BACK], [SUN], size=16, samples=8,
                                                          precision=precision),
                                                 total, ["spheres[0].center", "lights[0].direction"])
    for field in grads["float64"]:
        np.testing.assert_allclose(grads["float32"][field], grads["float64"][field], rtol=1e-3,
                                   atol=1e-3 * np.abs(grads["float64"][field]).max())


@pytest.mark.slow
def test_the_issues_table_scene_at_64_pixels():
    """The scene of the table in docs/drjit.md (validation.edge_gradients): at 64 x 64 and 16^2 samples,
    the image's sum against central differences at 64^2 samples, every field of the table; the interior
    term alone (today's AD) is off by more than 15 % on each."""
    from validation.edge_gradients import table_scene

    scene, converged = table_scene(64, 16), table_scene(64, 64)
    fields = [("spheres[0].center", 0), ("spheres[0].radius", 0), ("lights[0].direction", 0),
              ("lights[0].direction", 1)]
    _, grads = reference.gradient(scene, total, sorted({f for f, _ in fields}))
    _, interior = reference.gradient(scene, total, sorted({f for f, _ in fields}), boundary=False)
    for field, component in fields:
        fd, spread = finite_difference(converged, field, component, (0.02, 0.04))
        ours = float(np.atleast_1d(grads[field])[component])
        assert spread < 0.02 * abs(fd) and abs(ours - fd) <= max(0.01 * abs(fd), spread), (field, ours, fd, spread)
        assert abs(float(np.atleast_1d(interior[field])[component]) - fd) > 0.15 * abs(fd)


def test_the_cost_tables_stages_clock_each_step_of_a_gradient_and_put_it_back():
    """:func:`validation.edge_gradients._stage_times` (the table's "where ours goes"): a time for each step
    of the boundary term in every call, their sum within the call's, the steps put back afterwards, also
    when the call fails; the sentence's rest is the call's time less the steps'."""
    from validation.edge_gradients import STAGES, _stage_times, _stages_sentence, table_scene

    scene = table_scene(16, 1)
    steps = {name: getattr(boundary, name) for name in STAGES}
    spent = _stage_times(lambda: reference.gradient(scene, total, ["spheres[0].radius"]), 2)
    assert all(getattr(boundary, name) is steps[name] for name in STAGES)
    assert set(spent) == {*STAGES, "total"} and all(len(values) == 2 for values in spent.values())
    for k in range(2):
        assert all(spent[name][k] > 0 for name in STAGES)
        assert sum(spent[name][k] for name in STAGES) < spent["total"][k]
    with pytest.raises(ZeroDivisionError):
        _stage_times(lambda: 1 / 0, 1)
    assert all(getattr(boundary, name) is steps[name] for name in STAGES)
    made = {**{name: [1e-3, 3e-3] for name in STAGES},  # rests 5 and 5 ms
            "total": [len(STAGES) * 1e-3 + 5e-3, len(STAGES) * 3e-3 + 5e-3]}
    assert _stages_sentence(made).endswith("the rest, the interior term (its tracing, and waits for its kernels), 5")


@pytest.mark.parametrize("field", ["lights[0].direction", "spheres[0].radius"])
def test_the_cost_tables_light_direction_alone_takes_no_silhouette(field, monkeypatch):
    """The cost table's claim for a gradient in one field alone: the table scene's light direction moves no
    silhouette, and its gradient makes neither a silhouette's curve nor the correction's points; the
    radius makes both (the control)."""
    from validation.edge_gradients import table_scene

    made = []
    points = boundary.boundary_points
    monkeypatch.setattr(boundary, "boundary_points", lambda *args: made.append(points(*args)) or made[-1])
    reference.gradient(table_scene(16, 1), total, [field])
    kinds = {curve.kind for curve in made[0].curves}
    assert "shadow" in kinds
    if field.startswith("lights"):
        assert "silhouette" not in kinds and made[0].windows == []
    else:
        assert "silhouette" in kinds and len(made[0].windows) == 1


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="MALLOC_TOP_PAD_ is glibc's")
def test_the_cost_tables_heap_pad_takes_a_gradients_page_faults_away():
    """:func:`validation.edge_gradients.cost`'s heap sentence: in a fresh process a warm gradient of the
    table's scene faults pages in by default (glibc gives the heap's free top back), and with
    ``MALLOC_TOP_PAD_`` at :data:`~validation.edge_gradients.TOP_PAD` a tenth as many or fewer (measured: 397
    and 1 at 16 samples a pixel); the sentence gives both processes' medians."""
    from validation.edge_gradients import TOP_PAD, _heap_sentence, _in_process

    plain = _in_process("_warm_ratio(64, 1, 3)", {})
    padded = _in_process("_warm_ratio(64, 1, 3)", {"MALLOC_TOP_PAD_": str(TOP_PAD)})
    assert plain["faults"] > 50 and padded["faults"] < plain["faults"] / 10, (plain, padded)
    sentence = _heap_sentence({"top_pad": TOP_PAD, "plain": [plain], "padded": [padded]})
    assert f"{padded['ratio']:.2g} × the render" in sentence and f"without, {plain['ratio']:.2g} ×" in sentence


def _correction_part(scene, loss, field, monkeypatch, **settings):
    """The silhouette correction's part of ``field``'s gradient: the gradient less the one without it, under
    ``settings`` of :mod:`reference.drjit_backend.boundary` (restored after)."""
    with monkeypatch.context() as patch:
        for name, value in settings.items():
            patch.setattr(boundary, name, value)
        _, whole = reference.gradient(scene, loss, [field])
        patch.setattr(boundary, "silhouette_correction", lambda *args, **kwargs: None)
        _, without = reference.gradient(scene, loss, [field])
    return whole[field] - without[field]


@pytest.mark.parametrize("broken", [None, "no kinks", "no meetings in y"])
def test_the_silhouette_correction_converges_with_its_nodes(broken, monkeypatch):
    """The correction's integral, by its default rule (:data:`~reference.drjit_backend.boundary.GAUSS` nodes a
    piece of a line, :data:`~reference.drjit_backend.boundary.GAUSS_Y` lines a piece of a row), is that of a
    rule with 8 times the nodes and lines to 0.3 % (measured: 0.23 %, from the three nodes along a line: at
    four, 0.004 %; twice the nodes and lines are within 1e-7 of 16 times), on the L2 loss of a scene whose
    terminator crosses the windows: every place where its integrand jumps or bends is a cut of the pieces.
    Left uncut, the terminator in x (8 % off) or in y where it meets the silhouette or is tangent to the
    lines (3 % off), the rule is off by more than 1 % (negative controls)."""
    scene, loss, _ = l2_case(24, 16)
    if broken == "no kinks":
        monkeypatch.setattr(boundary, "kinks", lambda moved, k: [])
    elif broken == "no meetings in y":
        monkeypatch.setattr(boundary.edges, "circles_meet", lambda *args: np.full((2, 3), np.nan))
        monkeypatch.setattr(boundary.edges, "line_tangencies", lambda *args: np.full(2, np.nan))
    default = _correction_part(scene, loss, "spheres[0].radius", monkeypatch)
    fine = _correction_part(scene, loss, "spheres[0].radius", monkeypatch, GAUSS=8 * boundary.GAUSS,
                            GAUSS_Y=8 * boundary.GAUSS_Y)
    if broken is None:
        assert abs(default - fine) <= 3e-3 * abs(fine), (default, fine)
    else:
        assert abs(default - fine) > 1e-2 * abs(fine), (default, fine)



#: A near sphere whose silhouette crosses the far one's where the far one's terminator meets it, within the
#: correction's windows of the far sphere (a scene of the random probes, its values as drawn).
PASSING = ({"center": [-0.3621514385033067, -0.1523738645822294, 3.635919604020507], "radius": 0.5067109439343394,
            "albedo": [0.3, 0.7, 0.5], "ambient": 0.1},
           {"center": [0.27360102577738515, -0.17539091395251188, 5.82844488527453], "radius": 0.5447846369246061,
            "albedo": [0.8, 0.6, 0.4], "ambient": 0.1},
           {"direction": [-0.4939301650044192, -0.8272178410710667, -0.26785002429051724]})
#: Two spheres that meet, the circle where they meet crossing the second one's silhouette (a scene of the
#: random probes, its values as drawn).
MET = ({"center": [-0.25346123382716956, -0.18042277237495025, 4.588558373261279], "radius": 0.595957506280276,
        "albedo": [0.8, 0.6, 0.4], "ambient": 0.1},
       {"center": [-0.16350944541631698, -0.2799481143083427, 4.647228246918009], "radius": 0.5510883969711133,
        "albedo": [0.3, 0.7, 0.5], "ambient": 0.1},
       {"direction": [-0.4737185939286712, 0.3190725638730789, -0.820843098740376]})


@pytest.mark.parametrize("toward", [(0.5, 0.6, -1.0), (0.5, 0.6, 1.0)])
def test_a_shadow_only_past_its_receivers_terminator_is_no_curve(toward):
    """:func:`boundary._may_cast`: the table's background can shade its front sphere only past the front
    sphere's terminator (the light comes from the camera's side), where ``lit`` is false anyway, so the
    background casts no curve on it; with the light from behind the background (the control) it does, and
    the front sphere casts none on the background's lit side."""
    from reference.camera import move_universe
    from validation.edge_gradients import table_scene

    scene = table_scene(16, 1)
    moved = move_universe(replace(scene, lights=(replace(scene.lights[0], direction=toward),)))
    geometry = [(np.asarray(s.center, np.float64), float(s.radius)) for s in moved.spheres]
    cast = {spec.spheres for spec in boundary._shadow_specs(moved, {0, 1}, {0}, geometry)}
    assert cast == ({(0, 1)} if toward[2] < 0 else {(1, 0)})


def test_a_sphere_wholly_behind_another_cuts_nothing_of_its_correction(monkeypatch):
    """:func:`boundary._seen_near` leaves out a sphere whose nearest point is farther than all of sphere
    ``k``: it neither hides ``k`` nor meets it. The table's background is wholly behind its front sphere,
    which is not wholly behind the background; on :data:`PASSING` (the far sphere wholly behind the near
    one), the near sphere's radius moves by 1.3e-7 of itself when the far sphere's silhouette cuts its
    correction's pieces too (within 1e-6: the cuts it took bent nothing)."""
    from reference.camera import move_universe
    from validation.edge_gradients import table_scene

    moved = move_universe(table_scene(16, 1))
    assert boundary._seen_near(moved, 0) == [] and boundary._seen_near(moved, 1) == [0]
    scene = scene_of(list(PASSING[:2]), [PASSING[2]], size=20, samples=4)
    assert boundary._seen_near(move_universe(scene), 0) == []
    _, ours = reference.gradient(scene, total, ["spheres[0].radius"])
    seen = boundary._seen_near
    monkeypatch.setattr(boundary, "_seen_near", lambda moved, k: [j for j in range(len(moved.spheres)) if j != k])
    _, cut = reference.gradient(scene, total, ["spheres[0].radius"])
    assert seen(move_universe(scene), 1) == [0]
    assert abs(ours["spheres[0].radius"] - cut["spheres[0].radius"]) <= 1e-6 * abs(cut["spheres[0].radius"])


@pytest.mark.parametrize("broken", [False, True])
@pytest.mark.parametrize("case", ["a kink passes behind a silhouette", "two spheres meet"])
def test_the_corrections_rows_are_cut_where_its_integrand_bends_across_them(case, broken, monkeypatch):
    """Cuts of the correction's rows (:func:`boundary._lines_across`) that no other test asks for. Where the
    far sphere of :data:`PASSING`'s terminator passes behind the near sphere's silhouette inside the far
    sphere's windows, the kink of ``dL/dz`` leaves a line's visible stretch (:func:`boundary._traces`); where
    the circle on which the spheres of :data:`MET` meet crosses the second's silhouette, is tangent to the
    lines or crosses a column, the kink there moves in or out of a pixel's piece of a line. Across the lines
    a pixel's integral bends there. The correction's part of one pixel's gradient in the far (second)
    sphere's centre is that of four times its lines to 1e-4 (measured: 6e-6 and 4e-6). Uncut (the traces'
    passing behind, or the meeting circle among the rows' kinks, left out: negative controls), it is off by
    more than 1 % (measured: 4 to 5 %, and 2 to 4 %; 0.3 % and 0.1 % of the pixel's gradient)."""
    spheres, light, pixel, components = ((PASSING, PASSING[2], (9, 10), slice(0, 2)) if case.startswith("a kink")
                                         else (MET, MET[2], (10, 7), slice(0, 3)))
    scene = scene_of(list(spheres[:2]), [light], size=20, samples=4)
    weights = np.zeros((20, 20, 3))
    weights[pixel] = 1
    tensor = reference.drjit_backend.device.types("float64").Tensor(weights)

    def loss(image):
        return dr.sum(image * tensor, axis=None).array

    if broken and case.startswith("a kink"):
        traces = boundary._traces
        monkeypatch.setattr(boundary, "_traces", lambda centre, r, plane, near, columns: traces(centre, r, plane, [],
                                                                                              columns))
    elif broken:
        lines = boundary._lines_across
        monkeypatch.setattr(boundary, "_lines_across", lambda *args: lines(
            *args[:-1], [(other, None) for other, _ in args[-1]]))
    default = _correction_part(scene, loss, "spheres[1].center", monkeypatch)
    fine = _correction_part(scene, loss, "spheres[1].center", monkeypatch, GAUSS_Y=4 * boundary.GAUSS_Y)
    assert np.abs(fine[components]).min() > 1e-3
    error = np.abs(default / fine - 1)[components]
    if broken:
        assert error.min() > 1e-2, (default, fine)
    else:
        assert error.max() <= 1e-4, (default, fine)

@pytest.mark.slow
def test_the_gradient_converges_to_the_pixel_integrals_as_the_samples_grow():
    """The interior term is a sum over the render's ``S x S`` points, and its integrand jumps across the
    curves (the shading's derivative inside a silhouette or on a terminator's lit side, and none outside):
    the lattice sums those jumps with an error of up to a point's share in each pixel the curve crosses,
    which changes sign from one ``S`` to the next. On a loss whose pixels' parts cancel to a tenth (the
    L2 scene's radius at 24 x 24, its pixel weights fixed) that was 14 % at 4^2 samples, 0.6 % at 8^2 and
    0.7 % at 16^2; at 64^2, ours is within 0.3 % of the derivative of the pixel integrals (the edge-following
    reference), and the plain sum of the image within 0.1 % at 16^2."""
    from dataclasses import replace

    scene, _, weights = l2_case(24, 16)
    T = reference.drjit_backend.device.types("float64")
    for w, samples, tolerance in ((weights, 64, 3e-3), (np.ones_like(weights), 16, 1e-3)):
        tensor = T.Tensor(w)
        fd, spread = edge_difference(scene, "spheres[0].radius", 0, w)
        assert spread < 1e-4 * abs(fd)
        _, grads = reference.gradient(replace(scene, render=replace(scene.render, samples=samples)),
                                      lambda image: dr.sum(image * tensor, axis=None).array, ["spheres[0].radius"])
        assert abs(grads["spheres[0].radius"] - fd) <= tolerance * abs(fd), (samples, grads["spheres[0].radius"], fd)
