import math

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    PolarPriors,
    RefractiveIndexFit,
    estimate_refractive_index,
    render_polarisation,
    sphere_normals,
    view_directions,
)

K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def _plane(size: int = 64) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A tilted plane seen in perspective: one normal, a range of zeniths along the rays."""
    rays = view_directions(K, size, size)
    n = torch.tensor([0.0, 0.8, -0.6], dtype=torch.float64).view(1, 3, 1, 1).expand(1, 3, size, size)
    return n.contiguous(), rays, torch.ones(1, 1, size, size, dtype=torch.bool)


def _sphere(size: int = 64) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return sphere_normals(size, size, K, center=(0.0, 0.0, 2.2), radius=1.0, dtype=torch.float64)


def _measure(scene, eta, kind, noise=0.0, seed=0):
    """DOLP and AOLP measured by PolarPriors on a rendered pure-diffuse or pure-specular surface."""
    n, rays, mask = scene
    light = mask.to(torch.float64).expand(1, 3, *mask.shape[-2:])
    dark = torch.zeros_like(light)
    diffuse, specular = (light, dark) if kind == "diffuse" else (dark, light)
    quad = render_polarisation(n, rays, eta, diffuse, specular)
    if noise:
        quad = quad + noise * torch.randn(quad.shape, generator=torch.Generator().manual_seed(seed), dtype=quad.dtype)
    out = PolarPriors(compile=False)(quad, eta=1.5)
    return out.dolp, out.aolp


@pytest.mark.parametrize("kind", ["diffuse", "specular"])
@pytest.mark.parametrize("shape", ["sphere", "plane"])
@pytest.mark.parametrize("eta", [1.35, 1.5, 2.75])
def test_recovers_eta_noise_free(kind, shape, eta):
    scene = _sphere() if shape == "sphere" else _plane()
    rho, phi = _measure(scene, eta, kind)
    n, rays, mask = scene
    for a in (None, phi):
        fit = estimate_refractive_index(rho, n, rays, mask, kind, aolp=a)
        assert isinstance(fit, RefractiveIndexFit)
        assert bool(fit.determined.all())
        assert abs(float(fit.eta) - eta) < 1e-6
        assert float(fit.residual) < 1e-6 and int(fit.num_informative) > 100


@pytest.mark.parametrize("kind", ["diffuse", "specular"])
@pytest.mark.parametrize("shape", ["sphere", "plane"])
def test_recovers_eta_with_noise(kind, shape):
    scene = _sphere() if shape == "sphere" else _plane()
    n, rays, mask = scene
    errs, stds = [], []
    for seed in range(4):
        rho, phi = _measure(scene, 1.5, kind, noise=0.004, seed=seed)
        fit = estimate_refractive_index(rho, n, rays, mask, kind, aolp=phi)
        assert bool(fit.determined)
        errs.append(float(fit.eta) - 1.5)
        stds.append(float(fit.std))
    assert max(abs(e) for e in errs) < 0.03
    # the reported standard error is the right order of magnitude for the scatter seen
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert 0.1 * max(stds) < rms + 1e-4 and rms < 5 * max(stds) + 1e-3


def test_fits_at_the_range_bound_are_undetermined():
    n, rays, mask = _sphere()
    rho, phi = _measure((n, rays, mask), 2.75, "diffuse")
    fit = estimate_refractive_index(rho, n, rays, mask, "diffuse", eta_range=(1.0, 2.0))
    assert not bool(fit.determined) and math.isnan(float(fit.eta))


def test_degenerate_inputs_are_undetermined():
    size = 16
    front = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).view(1, 3, 1, 1).expand(2, 3, size, size)
    rho = torch.full((2, 1, size, size), 0.01, dtype=torch.float64)
    fit = estimate_refractive_index(rho, front, None, None)  # all fronto-parallel: nothing informative
    assert fit.num_informative.tolist() == [0, 0]
    assert not bool(fit.determined.any()) and bool(torch.isnan(fit.eta).all())
    assert bool(torch.isinf(fit.std).all())
    n, rays, mask = _sphere()
    rho, phi = _measure((n, rays, mask), 1.5, "diffuse")
    empty = estimate_refractive_index(rho, n, rays, torch.zeros_like(mask))
    assert int(empty.num_informative) == 0 and not bool(empty.determined)
    # differentiable through an undetermined fit too: zero, finite gradients
    rho_g = rho.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(
        estimate_refractive_index(rho_g, n, rays, torch.zeros_like(mask)).eta.nan_to_num().sum(), rho_g
    )
    assert bool((grad == 0).all())
    few = torch.zeros_like(mask)
    few[..., 10, 20:30] = True  # 10 oblique pixels: below min_pixels
    assert not bool(estimate_refractive_index(rho, n, rays, few, min_pixels=20).determined)


def test_unpolarised_noise_is_undetermined():
    n, rays, mask = _sphere()
    light = mask.to(torch.float64).expand(1, 3, 64, 64)
    quad = render_polarisation(
        n, rays, 1.5, light, torch.zeros_like(light), diffuse_dolp=torch.zeros_like(light[:, :1])
    )
    quad = quad + 0.004 * torch.randn(quad.shape, generator=torch.Generator().manual_seed(3), dtype=quad.dtype)
    out = PolarPriors(compile=False)(quad, eta=1.5)
    for kind in ("diffuse", "specular"):
        fit = estimate_refractive_index(out.dolp, n, rays, mask, kind, aolp=out.aolp)
        assert not bool(fit.determined), (kind, fit)


def test_batched_equals_per_image_and_groups_pool_images():
    scenes = [_sphere(), _plane(), _sphere()]
    etas = [1.4, 1.9, 1.6]
    meas = [_measure(s, e, "diffuse", noise=0.003, seed=i) for i, (s, e) in enumerate(zip(scenes, etas))]
    masks = [s[2].clone() for s in scenes]
    masks[2][:] = False  # one undetermined image in the batch
    cat = lambda xs: torch.cat(xs, 0)  # noqa: E731
    rho, phi = cat([m[0] for m in meas]), cat([m[1] for m in meas])
    n, rays, mask = cat([s[0] for s in scenes]), cat([s[1] for s in scenes]), cat(masks)
    batched = estimate_refractive_index(rho, n, rays, mask, aolp=phi)
    for i in range(3):
        one = estimate_refractive_index(
            rho[i : i + 1], n[i : i + 1], rays[i : i + 1], mask[i : i + 1], aolp=phi[i : i + 1]
        )
        for a, b in zip(batched, one):
            torch.testing.assert_close(a[i : i + 1], b, equal_nan=True)
    assert batched.determined.tolist() == [True, True, False]
    # images 0 and 2 of one object (mask of 2 restored): the pooled fit equals the fit of the images side by side
    mask[2] = scenes[2][2]
    pooled = estimate_refractive_index(rho, n, rays, mask, aolp=phi, groups=torch.tensor([0, 1, 0]))
    side = lambda x: torch.cat([x[0:1], x[2:3]], dim=-1)  # noqa: E731
    joint = estimate_refractive_index(side(rho), side(n), side(rays), side(mask), aolp=side(phi))
    assert pooled.eta.shape == (2,)
    torch.testing.assert_close(pooled.eta[0], joint.eta[0])
    assert int(pooled.num_informative[0]) == int(joint.num_informative[0])


def test_gradcheck_float64():
    n, rays, mask = _sphere(12)
    rho, phi = _measure((n, rays, mask), 1.6, "diffuse", noise=0.002, seed=1)
    rho = rho.clone().requires_grad_(True)
    phi = phi.clone().requires_grad_(True)
    n = n.clone().requires_grad_(True)

    def eta_of(rho, phi, n):
        fit = estimate_refractive_index(
            rho, n, rays, mask, "diffuse", aolp=phi, delta=0.003, min_pixels=5, grid_size=41
        )
        assert bool(fit.determined)
        return fit.eta

    assert gradcheck(eta_of, (rho, phi, n), eps=1e-6, atol=1e-6, fast_mode=True)
    n_s, rays_s, mask_s = _sphere(12)
    rho_s, _ = _measure((n_s, rays_s, mask_s), 1.6, "specular", noise=0.002, seed=2)
    rays_s = rays_s.clone().requires_grad_(True)
    assert gradcheck(
        lambda r, d: estimate_refractive_index(r, n_s, d, mask_s, "specular", min_pixels=5, grid_size=41).eta,
        (rho_s.clone().requires_grad_(True), rays_s),
        eps=1e-6,
        atol=1e-6,
        fast_mode=True,
    )


def test_float32_and_no_grad_paths_agree():
    n, rays, mask = _sphere()
    rho, phi = _measure((n, rays, mask), 1.5, "diffuse", noise=0.003)
    ref = estimate_refractive_index(rho, n, rays, mask, aolp=phi)
    f32 = estimate_refractive_index(rho.float(), n.float(), rays.float(), mask, aolp=phi.float())
    assert f32.eta.dtype == torch.float32
    assert abs(float(f32.eta) - float(ref.eta)) < 1e-4
    with_grad = estimate_refractive_index(rho.clone().requires_grad_(True), n, rays, mask, aolp=phi)
    torch.testing.assert_close(with_grad.eta.detach(), ref.eta)


def test_bad_inputs_raise_naming_the_argument():
    n, rays, mask = _sphere(8)
    rho = torch.zeros(1, 1, 8, 8, dtype=torch.float64)
    with pytest.raises(ValueError, match="kind"):
        estimate_refractive_index(rho, n, rays, mask, "metal")
    with pytest.raises(TypeError, match="mask"):
        estimate_refractive_index(rho, n, rays, mask.float())
    with pytest.raises(ValueError, match="mask"):
        estimate_refractive_index(rho, n, rays, mask[..., :4])
    with pytest.raises(ValueError, match="dolp"):
        estimate_refractive_index(rho[..., :4], n, rays, mask)
    with pytest.raises(ValueError, match="normals"):
        estimate_refractive_index(rho, n[:, :2], rays, mask)
    with pytest.raises(ValueError, match="view_dirs"):
        estimate_refractive_index(rho, n, rays[..., :4], mask)
    with pytest.raises(ValueError, match="aolp"):
        estimate_refractive_index(rho, n, rays, mask, aolp=rho[..., :4])
    with pytest.raises(ValueError, match="eta_range"):
        estimate_refractive_index(rho, n, rays, mask, eta_range=(0.5, 2.0))
    with pytest.raises(ValueError, match="groups"):
        estimate_refractive_index(rho, n, rays, mask, groups=torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="zenith"):
        estimate_refractive_index(rho, n, rays, mask, max_zenith=math.pi / 2)


def test_real_index_does_not_describe_a_metal():
    """Steel (2.76 + 3.84i) peaks near DOLP 0.57: a real index mimics its slow rise only by moving
    Brewster's angle toward grazing, so the fit runs to the upper bound of any range."""
    from pppkit.polar import dolp_specular_complex

    n, rays, mask = _sphere()
    light = mask.to(torch.float64).expand(1, 3, 64, 64)
    c = -(n * rays).sum(1, keepdim=True)
    metal = dolp_specular_complex(torch.acos(c.clamp(0, 1)), 2.76, 3.84) * mask
    quad = render_polarisation(n, rays, 2.75, torch.zeros_like(light), light, specular_dolp=metal)
    out = PolarPriors(compile=False)(quad, eta=2.75)
    fit = estimate_refractive_index(out.dolp, n, rays, mask, "specular", aolp=out.aolp)
    assert not bool(fit.determined) and float(fit.residual) > 0.05
    for top in (3.0, 8.0):
        wide = estimate_refractive_index(
            out.dolp,
            n,
            rays,
            mask,
            "specular",
            aolp=out.aolp,
            eta_range=(1.0, top),
            max_residual=math.inf,
            max_std=math.inf,
        )
        assert not bool(wide.determined) and int(wide.num_informative) > 1000
        inner = estimate_refractive_index(
            out.dolp,
            n,
            rays,
            mask,
            "specular",
            aolp=out.aolp,
            eta_range=(1.0, top - 0.01),
            max_residual=math.inf,
            max_std=math.inf,
        )
        assert float(inner.residual) > float(wide.residual)  # lower still at the top: the bound


def test_residual_is_the_median_absolute_residual_per_group():
    scenes = [_sphere(), _plane()]
    meas = [_measure(s, 1.5, "diffuse", noise=0.01, seed=i) for i, s in enumerate(scenes)]
    cat = lambda xs: torch.cat(xs, 0)  # noqa: E731
    rho, phi = cat([m[0] for m in meas]), cat([m[1] for m in meas])
    n, rays, mask = (cat([s[k] for s in scenes]) for k in range(3))
    fit = estimate_refractive_index(rho, n, rays, mask, aolp=phi)
    from pppkit.polar import dolp_diffuse

    for i in range(2):
        c = -(n[i] * rays[i]).sum(0)
        th = torch.acos(c.clamp(0, 1))
        keep = mask[i, 0] & (th >= math.radians(20)) & (th <= math.radians(85))
        signed = rho[i, 0] * torch.cos(2 * (phi[i, 0] - torch.atan2(*_ray_azimuth(n[i], rays[i]))))
        r = (signed - dolp_diffuse(th, float(fit.eta[i])))[keep].abs()
        assert int(fit.num_informative[i]) == int(keep.sum())
        torch.testing.assert_close(fit.residual[i], r.median(), atol=1e-9, rtol=0)


def _ray_azimuth(n, rays):
    """(sin α, cos α) of normals (3, H, W) in each pixel's ray frame."""
    from pppkit.polar import rotate_to_optical_axis

    local = rotate_to_optical_axis(n[None], rays[None])[0]
    return local[1], local[0]
