"""PolarPriors(projection=...): perspective (the default, unchanged) vs orthographic priors."""

import math

import pytest
import torch

from pppkit.apps.compose import compose_model
from pppkit.polar import PolarPriors, render_polarisation, rotate_from_optical_axis, sphere_normals, view_directions

SIZE = 48


def _intrinsics_60deg(size: int) -> torch.Tensor:
    f = (size / 2) / math.tan(math.radians(30))
    c = (size - 1) / 2
    return torch.tensor([[[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def _angle_deg(a, b):
    return torch.rad2deg(torch.atan2(torch.linalg.cross(a, b, dim=1).norm(dim=1), (a * b).sum(1)))


def _sphere_quad():
    K = _intrinsics_60deg(SIZE)
    n, d, mask = sphere_normals(SIZE, SIZE, K, center=(0.0, 0.0, 3.0), radius=1.4, dtype=torch.float64)
    radiance = torch.full((1, 3, SIZE, SIZE), 0.8, dtype=torch.float64)
    return render_polarisation(n, d, 1.5, radiance, torch.zeros_like(radiance)), d, mask


def test_unpolarised_light_gives_the_ray_or_the_optical_axis():
    # DOLP 0: diffuse zenith 0. Perspective: the normal faces back along each pixel's ray;
    # orthographic: along the optical axis everywhere, so the two differ by the ray's angle to the axis.
    d = view_directions(_intrinsics_60deg(SIZE), SIZE, SIZE)
    quad = torch.full((1, 4, 1, SIZE, SIZE), 0.3, dtype=torch.float64)
    persp = PolarPriors(projection="perspective")(quad, 1.5, d).normals_diffuse
    ortho = PolarPriors(projection="orthographic")(quad, 1.5, d).normals_diffuse
    torch.testing.assert_close(persp, -d)
    torch.testing.assert_close(ortho, torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).view(1, 3, 1, 1).expand_as(d))
    ray_angle = torch.rad2deg(torch.acos(d[:, 2]))
    torch.testing.assert_close(_angle_deg(persp, ortho), ray_angle, atol=1e-6, rtol=0)
    assert ray_angle.max() > 35  # the corners of a 60° field of view


def test_orthographic_normals_are_the_perspective_ones_before_the_ray_rotation():
    quad, d, mask = _sphere_quad()
    persp = PolarPriors()(quad, 1.5, d)
    ortho = PolarPriors(projection="orthographic")(quad, 1.5, d)
    for p, o in zip(
        (persp.normals_diffuse, persp.normals_specular1, persp.normals_specular2),
        (ortho.normals_diffuse, ortho.normals_specular1, ortho.normals_specular2),
    ):
        torch.testing.assert_close(rotate_from_optical_axis(o, d), p)
    # and on the sphere the orthographic assumption costs degrees (DESIGN.md: ~8° median at a 30° field of view)
    assert _angle_deg(ortho.normals_diffuse, persp.normals_diffuse)[mask[:, 0]].median() > 5
    torch.testing.assert_close(ortho.dolp, persp.dolp)  # only the normals change


def test_default_is_perspective_and_unchanged():
    quad, d, _ = _sphere_quad()
    assert PolarPriors().projection == "perspective"
    default = PolarPriors()(quad, 1.5, d)
    ortho_ignoring = PolarPriors(projection="orthographic")(quad, 1.5, d)
    without_rays = PolarPriors()(quad, 1.5)  # no rays: orthographic, as before
    torch.testing.assert_close(ortho_ignoring.normals, without_rays.normals)
    assert not torch.allclose(default.normals, without_rays.normals)


def test_bad_projection_and_the_model_switch():
    with pytest.raises(ValueError, match="projection"):
        PolarPriors(projection="weak-perspective")
    with torch.device("meta"):  # the priors layer only: no weights to initialise
        net = compose_model("pppnet", ["model/size=tiny", "++model.priors.projection=orthographic"])
        default = compose_model("pppnet", ["model/size=tiny"])
    assert net.priors.projection == "orthographic"
    assert default.priors.projection == "perspective"
