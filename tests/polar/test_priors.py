import math
import warnings

import pytest
import torch
from torch.autograd import gradcheck

from pppkit.polar import (
    PolarPriors,
    PolarPriorsResult,
    aolp,
    dolp,
    mirror_angles,
    render_polarisation,
    rotate_to_optical_axis,
    sphere_normals,
    stokes_from_intensities,
)
from pppkit.polar import priors as priors_module

SIZE = 96


def _intrinsics_60deg(size: int) -> torch.Tensor:
    f = (size / 2) / math.tan(math.radians(30))  # 60° horizontal field of view
    c = (size - 1) / 2
    return torch.tensor([[[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def _angular_error_mod_pi(pred, true, view_dirs):
    """Degrees between predicted and true normals, allowing the π azimuth flip about the ray."""
    if view_dirs is not None:
        pred, true = rotate_to_optical_axis(pred, view_dirs), rotate_to_optical_axis(true, view_dirs)
    flip = torch.tensor([-1.0, -1.0, 1.0], dtype=pred.dtype).view(1, 3, 1, 1)

    def angle(a, b):  # atan2 form: accurate near 0 (acos is not, in float32)
        return torch.atan2(torch.linalg.cross(a, b, dim=1).norm(dim=1), (a * b).sum(1))

    return torch.rad2deg(torch.minimum(angle(pred, true), angle(pred * flip, true)))


@pytest.mark.parametrize("perspective", [False, True], ids=["orthographic", "perspective60"])
@pytest.mark.parametrize("eta", [1.35, 1.5, 2.75])
def test_sphere_render_priors_round_trip(eta, perspective):
    K = _intrinsics_60deg(SIZE) if perspective else None
    n, d, mask = sphere_normals(SIZE, SIZE, K, center=(0.0, 0.0, 3.0), radius=1.4, dtype=torch.float64)
    ray = d if d is not None else torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).view(1, 3, 1, 1)
    zenith = torch.rad2deg(torch.acos((-(n * ray).sum(1)).clamp(-1, 1)))
    sel = mask[:, 0] & (zenith > 5) & (zenith < 85)
    assert sel.sum() > 1000 and zenith[sel].max() > 80  # the test covers the stated zenith range
    radiance = torch.full((1, 3, SIZE, SIZE), 0.8, dtype=torch.float64)
    priors = PolarPriors()
    diffuse = priors(render_polarisation(n, d, eta, radiance, torch.zeros_like(radiance)), eta, d)
    err_d = _angular_error_mod_pi(diffuse.normals_diffuse, n, d)[sel]
    assert err_d.max() < 0.1
    specular = priors(render_polarisation(n, d, eta, torch.zeros_like(radiance), radiance), eta, d)
    err_s = torch.minimum(
        _angular_error_mod_pi(specular.normals_specular1, n, d), _angular_error_mod_pi(specular.normals_specular2, n, d)
    )[sel]
    assert err_s.max() < 0.1


def test_sphere_round_trip_float32():
    n, d, mask = sphere_normals(SIZE, SIZE, _intrinsics_60deg(SIZE), radius=1.4)
    radiance = torch.full((1, 1, SIZE, SIZE), 0.5)
    out = PolarPriors()(render_polarisation(n, d, 1.5, radiance, torch.zeros_like(radiance)), 1.5, d)
    zenith = torch.rad2deg(torch.acos((-(n * d).sum(1)).clamp(-1, 1)))
    sel = mask[:, 0] & (zenith > 5) & (zenith < 85)
    assert _angular_error_mod_pi(out.normals_diffuse, n, d)[sel].max() < 0.1


def test_orthographic_priors_are_wrong_for_a_wide_view():
    # the perspective correction matters: without the rays, a 60° FoV sphere is off by degrees
    n, d, mask = sphere_normals(SIZE, SIZE, _intrinsics_60deg(SIZE), radius=1.4, dtype=torch.float64)
    radiance = torch.ones(1, 1, SIZE, SIZE, dtype=torch.float64)
    quad = render_polarisation(n, d, 1.5, radiance, torch.zeros_like(radiance))
    ortho = PolarPriors()(quad, 1.5).normals_diffuse
    assert _angular_error_mod_pi(ortho, n, d)[mask[:, 0]].median() > 2


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("b,c", [(1, 1), (2, 3)])
def test_result_shapes_dtypes_and_luminance(b, c, dtype):
    quad = torch.rand(b, 4, c, 6, 7, dtype=dtype)
    out = PolarPriors()(quad, torch.full((b,), 1.5, dtype=dtype))
    assert isinstance(out, PolarPriorsResult)
    assert out.intensity.shape == (b, c, 6, 7) and out.aolp.shape == (b, 1, 6, 7) and out.dolp.shape == (b, 1, 6, 7)
    assert out.normals.shape == (b, 9, 6, 7) and all(t.dtype == dtype for t in out)
    torch.testing.assert_close(out.intensity, quad.mean(1))
    weights = torch.tensor([0.2126, 0.7152, 0.0722] if c == 3 else [1.0], dtype=dtype).view(1, 1, c, 1, 1)
    lum = stokes_from_intensities((quad * weights).sum(2, keepdim=True))
    torch.testing.assert_close(out.dolp, dolp(lum))
    torch.testing.assert_close(out.aolp, aolp(lum))
    torch.testing.assert_close(out.normals[:, :3].norm(dim=1), torch.ones(b, 6, 7, dtype=dtype))
    per = PolarPriors(per_channel=True)(quad, 1.5)
    assert per.aolp.shape == (b, c, 6, 7) and per.dolp.shape == (b, c, 6, 7)
    torch.testing.assert_close(per.dolp, dolp(stokes_from_intensities(quad)))
    torch.testing.assert_close(per.normals, out.normals)


def test_custom_angles_and_weights():
    quad = torch.rand(1, 4, 3, 4, 4, dtype=torch.float64)
    mirrored = PolarPriors(angles=mirror_angles())(quad, 1.5)
    torch.testing.assert_close(mirrored.aolp, (-PolarPriors()(quad, 1.5).aolp) % math.pi)
    six = (0.0, 0.4, 0.9, 1.3, 2.1, 2.8)
    out = PolarPriors(angles=six, luminance_weights=(1.0, 0.0, 0.0))(torch.rand(1, 6, 3, 4, 4), 1.5)
    assert out.intensity.shape == (1, 3, 4, 4)
    with pytest.raises(ValueError, match="luminance_weights"):
        PolarPriors(luminance_weights=(1.0, 0.0))(quad, 1.5)
    with pytest.raises(ValueError, match="angles"):
        PolarPriors(angles=(0.0, 0.0, 0.0, 0.0))


def test_edges_dark_and_nan_pixels():
    quad = torch.rand(1, 4, 3, 5, 5)
    quad[..., 0, 0] = 0.0
    quad[..., 1, 1] = -0.01
    quad[0, 2, 1, 3, 3] = float("nan")
    out = PolarPriors()(quad, 1.5)
    assert out.dolp[0, 0, 0, 0] == 0 and out.dolp[0, 0, 1, 1] == 0
    assert torch.isnan(out.dolp[0, 0, 3, 3]) and torch.isnan(out.normals[0, :, 3, 3]).all()
    finite = torch.ones(5, 5, dtype=torch.bool)
    finite[3, 3] = False
    assert torch.isfinite(out.normals[0][:, finite]).all()
    torch.testing.assert_close(out.normals_diffuse[0, :, 0, 0], torch.tensor([0.0, 0.0, -1.0]))


def test_gradcheck_end_to_end():
    g = torch.Generator().manual_seed(3)
    quad = (torch.rand(1, 4, 3, 3, 3, generator=g, dtype=torch.float64) + 0.5).requires_grad_()
    priors = PolarPriors()
    assert gradcheck(lambda q: tuple(priors(q, 1.5)), (quad,))
    dark = torch.zeros(1, 4, 3, 2, 2, dtype=torch.float64, requires_grad=True)
    flat = torch.ones(1, 4, 3, 2, 2, dtype=torch.float64, requires_grad=True)
    for q in (dark, flat):
        sum(t.sum() for t in priors(q, 1.5)).backward()
        assert torch.isfinite(q.grad).all()


def test_input_errors():
    with pytest.raises(ValueError, match=r"quad must be \(B, 4, C, H, W\)"):
        PolarPriors()(torch.rand(1, 4, 5, 5), 1.5)
    with pytest.raises(ValueError, match="view_dirs"):
        PolarPriors()(torch.rand(1, 4, 1, 5, 5), 1.5, torch.rand(1, 3, 4, 5))
    with pytest.raises(ValueError, match="eta"):
        PolarPriors()(torch.rand(2, 4, 1, 5, 5), torch.tensor([1.5, 1.5, 1.5]))


@pytest.mark.parametrize("channels", [1, 3])
def test_channel_last_quadruplet_is_refused(channels):
    quad = torch.rand(2, 4, 3, 64, 48)
    last = quad.permute(0, 1, 3, 4, 2)[..., :channels].contiguous()  # (B, 4, H, W, C)
    with pytest.raises(
        ValueError, match=r"quad must be \(B, 4, C, H, W\), got \(2, 4, 64, 48, \d\): it looks channel-last"
    ):
        PolarPriors()(last, 1.5)
    out = PolarPriors()(last.permute(0, 1, 4, 2, 3), 1.5)  # the permutation the message names
    assert out.intensity.shape == (2, channels, 64, 48)


def test_kernel_selection_keeps_small_and_differentiable_inputs_eager(monkeypatch):
    from pppkit.polar import priors as priors_module

    def compiled(*args):
        raise RuntimeError("no compiler here")

    monkeypatch.setattr(priors_module, "_compiled_kernel", lambda: compiled)  # no real compile in the default run
    p = PolarPriors()
    small = torch.rand(1, 4, 3, 8, 8)
    assert p._select_kernel(small, False) is priors_module._priors_kernel
    monkeypatch.setattr(priors_module, "COMPILE_MIN_PIXELS", 16)
    assert p._select_kernel(small, False) is compiled
    # a failing compile warns once and falls back to the (identical) eager math
    with pytest.warns(UserWarning, match="torch.compile failed"):
        out = p(small, 1.5)
    torch.testing.assert_close(out.normals, PolarPriors(compile=False)(small, 1.5).normals)
    assert p._select_kernel(small, False) is priors_module._priors_kernel
    p = PolarPriors()
    assert p._select_kernel(small, True) is priors_module._priors_kernel
    monkeypatch.setenv("PPPKIT_COMPILE", "0")
    assert p._select_kernel(small, False) is priors_module._priors_kernel
    assert PolarPriors(compile=False)._select_kernel(small, False) is priors_module._priors_kernel


@pytest.mark.slow
def test_compiled_kernel_matches_eager():
    n, d, _ = sphere_normals(64, 64, _intrinsics_60deg(64), radius=1.4)
    radiance = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(0))
    quad = render_polarisation(n.expand(2, -1, -1, -1), d.expand(2, -1, -1, -1), 1.5, radiance, 0.5 * radiance)
    eta = torch.tensor([1.5, 2.75])
    priors = PolarPriors(compile=True)
    with torch.inference_mode(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        interfaces = torch.tensor([1, 4])  # a diffuse and a thin-walled glass sample
        eager = PolarPriors(compile=False)(quad, eta, d.expand(2, -1, -1, -1), interfaces)
        compiled = priors(quad, eta, d.expand(2, -1, -1, -1), interfaces)
    # a failed compile falls back to eager with a warning and switches compile off: the compiled path must have run
    assert not [w for w in caught if "torch.compile failed" in str(w.message)], [str(w.message) for w in caught]
    assert priors.compile is True and priors._select_kernel(quad, False) is priors_module._compiled_kernel()
    for a, b in zip(eager, compiled):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)


def test_first_compiled_call_is_announced_once(monkeypatch, caplog):
    from pppkit.polar import priors as priors_module

    monkeypatch.setattr(priors_module, "_compiled_kernel", lambda: lambda *args: priors_module._priors_kernel(*args))
    priors_module._announce_compilation.cache_clear()
    p = PolarPriors(compile=True)
    quad = torch.rand(1, 4, 3, 4, 4)
    with caplog.at_level("INFO", logger="pppkit.polar.priors"):
        p(quad, 1.5)
        p(quad, 1.5)
        PolarPriors(compile=False)(quad, 1.5)
    lines = [r.getMessage() for r in caplog.records if "compiling" in r.getMessage()]
    assert len(lines) == 1 and "first call takes ~10 s" in lines[0]


def _quad(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(2, 4, 3, 6, 6, generator=g, dtype=torch.float64) * 0.6 + 0.2


@pytest.mark.parametrize("scale", [255.0, 65535.0])
def test_aolp_dolp_and_normals_are_scale_free(scale):
    quad = _quad()
    a, b = PolarPriors(compile=False)(quad, eta=1.5), PolarPriors(compile=False)(quad * scale, eta=1.5)
    for name in ("aolp", "dolp", "normals_diffuse", "normals_specular1", "normals_specular2"):
        torch.testing.assert_close(getattr(b, name), getattr(a, name), rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(b.intensity, a.intensity * scale)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_intensity_spoils_only_its_own_pixel(value):
    quad = _quad()
    bad = quad.clone()
    bad[1, 2, 0, 3, 4] = value
    a, b = PolarPriors(compile=False)(quad, eta=1.5), PolarPriors(compile=False)(bad, eta=1.5)
    assert not torch.isfinite(b.intensity[1, 0, 3, 4])
    if value != -float("inf"):  # a luminance of -inf is a dark pixel: DOLP 0
        assert not torch.isfinite(b.dolp[1, :, 3, 4]).all() and not torch.isfinite(b.normals[1, :, 3, 4]).all()
    keep = torch.ones(2, 6, 6, dtype=torch.bool)
    keep[1, 3, 4] = False
    for name in b._fields:
        got, want = getattr(b, name).movedim(1, -1)[keep], getattr(a, name).movedim(1, -1)[keep]
        torch.testing.assert_close(got, want, rtol=0, atol=0)


def test_negative_intensities_are_not_clipped_and_a_dark_pixel_is_unpolarised():
    quad = _quad()
    quad[0, 0, :, 1, 1] = -0.05  # one image below zero: used as it is
    quad[0, :, :, 2, 2] = -0.3  # luminance S0 < 0
    out = PolarPriors(compile=False)(quad, eta=1.5)
    clipped = PolarPriors(compile=False)(quad.clamp(min=0), eta=1.5)
    assert out.intensity[0, 0, 1, 1] < clipped.intensity[0, 0, 1, 1]
    assert out.dolp[0, 0, 1, 1] != clipped.dolp[0, 0, 1, 1]
    assert out.dolp[0, 0, 2, 2] == 0 and out.aolp[0, 0, 2, 2] == 0
    assert out.dolp.min() >= 0 and out.dolp.max() <= 1
    torch.testing.assert_close(
        out.normals_diffuse[0, :, 2, 2].abs(), torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    )
