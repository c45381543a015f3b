from dataclasses import replace

import numpy as np
import pytest
import torch
import trimesh

from pppkit.polar import (
    PolarPriors,
    dolp,
    dolp_specular,
    rotate_to_optical_axis,
    stokes_from_intensities,
    view_directions,
)
from pppkit.sim import (
    Body,
    Material,
    SceneConfig,
    cast_rays,
    fresnel_reflectance,
    fresnel_rs_rp,
    get_object,
    object_from_mesh,
    pixel_rays,
    render_frame,
)

from .conftest import SMALL, angle_deg, flip_azimuth

CLEAN = SceneConfig(num_clutter=(0, 0), noise=False, bits=0, exposure=(0.3, 0.3))


def _backproject(frame):
    K = frame.K
    H, W = frame.depth.shape
    v, u = np.mgrid[0:H, 0:W]
    x = (u - K[0, 2]) / K[0, 0] * frame.depth
    y = (v - K[1, 2]) / K[1, 1] * frame.depth
    return np.stack([x, y, frame.depth])  # (3, H, W)


@pytest.mark.parametrize("name", ["teapot", "fork", "bottle"])
def test_nocs_backprojection_matches_depth(name):
    obj = get_object(name)
    frame = render_frame(obj, seed=5, camera=SMALL, config=SceneConfig(num_clutter=(2, 2)))
    m = frame.mask_visib
    assert m.sum() > 100
    model = (frame.nocs[:, m].T.astype(np.float64) - 0.5) * obj.extents.astype(np.float64)
    cam = model @ frame.R.T + frame.t
    pts = _backproject(frame)[:, m].T
    err = np.linalg.norm(cam - pts, axis=1)
    # float32 depth / NOCS storage: errors of a few micrometres, far below 1 mm
    assert err.max() < 1e-3
    assert np.median(err) < 1e-4


def test_normals_agree_with_depth_finite_differences():
    frame = render_frame("teapot", seed=2, camera=SMALL.scaled(2.0), config=CLEAN)
    p = _backproject(frame)
    du = p[:, 1:-1, 2:] - p[:, 1:-1, :-2]
    dv = p[:, 2:, 1:-1] - p[:, :-2, 1:-1]
    n_fd = np.cross(dv, du, axis=0)  # y-down, x-right: dv x du points toward the camera
    n_fd /= np.linalg.norm(n_fd, axis=0, keepdims=True) + 1e-30
    m = frame.mask_visib
    inner = m[1:-1, 1:-1] & m[1:-1, 2:] & m[1:-1, :-2] & m[2:, 1:-1] & m[:-2, 1:-1]
    # smooth surface only: neighbouring depths change little (no silhouettes / creases)
    smooth = inner & (np.abs(du[2]) < 0.004) & (np.abs(dv[2]) < 0.004)
    err = angle_deg(n_fd, frame.normals[:, 1:-1, 1:-1])[smooth]
    assert smooth.sum() > 500
    assert np.median(err) < 3.0
    assert np.mean(err < 10.0) > 0.9
    # GT normals are unit and face the camera
    rays = pixel_rays(SMALL.scaled(2.0)).transpose(2, 0, 1)
    n = frame.normals[:, m]
    assert np.allclose(np.linalg.norm(n, axis=0), 1.0, atol=1e-5)
    assert ((n * rays[:, m]).sum(0) <= 1e-6).all()


def test_masks_agree_with_depth_and_independent_raycast():
    obj = get_object("cup")
    config = SceneConfig(num_clutter=(3, 3), occluder_prob=1.0)
    # a scene whose target is partly occluded by clutter
    frame = next(
        f
        for f in (render_frame(obj, seed=s, camera=SMALL, config=config) for s in range(20))
        if 0.3 <= f.visib_fract < 0.97
    )
    assert (frame.mask_visib <= frame.mask).all()
    # independent full-image cast of the target alone (trimesh's own location query) gives the full mask
    rays = pixel_rays(SMALL).reshape(-1, 3)
    mesh = obj.mesh.copy()
    mesh.apply_transform(np.vstack([np.hstack([frame.R, frame.t[:, None]]), [0, 0, 0, 1]]))
    locs, idx, _ = mesh.ray.intersects_location(np.zeros_like(rays), rays, multiple_hits=False)
    full = np.zeros(len(rays), bool)
    full[idx] = True
    assert (full.reshape(frame.mask.shape) != frame.mask).sum() <= 2  # float32 Embree edge rays
    # visible target pixels: the scene depth is the target's depth; occluded ones: something closer
    z_target = np.full(len(rays), np.inf)
    z_target[idx] = locs[:, 2]
    z_target = z_target.reshape(frame.mask.shape)
    both = frame.mask_visib & full.reshape(frame.mask.shape)
    assert np.allclose(frame.depth[both], z_target[both], atol=1e-5)
    occluded = frame.mask & ~frame.mask_visib
    assert occluded.sum() > 0
    assert (frame.depth[occluded] < z_target[occluded]).all()
    assert np.isfinite(frame.depth).all() and (frame.depth > 0).all()
    # boxes and statistics
    ys, xs = np.nonzero(frame.mask_visib)
    assert frame.bbox_visib.tolist() == [
        xs.min(),
        ys.min(),
        xs.max() - xs.min() + 1,
        ys.max() - ys.min() + 1,
    ]
    assert frame.px_count_visib == frame.mask_visib.sum()
    assert frame.visib_fract == pytest.approx(frame.mask_visib.sum() / frame.mask.sum())
    assert frame.visib_fract >= 0.3  # occluding clutter is removed below min_visib_fract


def test_seed_determinism():
    a = render_frame("bottle", seed=(1, 2, 3), camera=SMALL)
    b = render_frame("bottle", seed=(1, 2, 3), camera=SMALL)
    c = render_frame("bottle", seed=(1, 2, 4), camera=SMALL)
    for key in ("quad", "depth", "mask", "mask_visib", "normals", "nocs", "R", "t"):
        assert getattr(a, key).tobytes() == getattr(b, key).tobytes(), key
    assert a.quad.tobytes() != c.quad.tobytes()
    # 8-bit quantisation: values are multiples of 1/255
    assert np.allclose(np.round(a.quad * 255) / 255, a.quad)
    assert a.quad.dtype == np.float32 and a.quad.min() >= 0 and a.quad.max() <= 1


def test_cast_rays_analytic_box():
    body = Body(trimesh.creation.box((0.2, 0.2, 0.2)), np.eye(3), np.array([0.05, 0.0, 1.0]))
    d = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [1.0, 0.0, 0.0]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = cast_rays(body, np.zeros((3, 3)), d)
    assert hits.ray.tolist() == [0, 1]
    assert np.allclose(hits.dist[0], 0.9)
    assert np.allclose(hits.dist[1] * d[1, 2], 0.9)  # front face z = 0.9
    assert np.allclose(hits.normals, [[0, 0, -1], [0, 0, -1]])
    assert np.allclose(hits.bary.sum(1), 1.0)


def test_fresnel_helpers():
    c = np.cos(np.linspace(0.0, 1.5, 20))
    rs, rp = fresnel_rs_rp(c, 1.5)
    rho = (rs - rp) / (rs + rp)
    ref = dolp_specular(torch.from_numpy(np.arccos(c)), 1.5).numpy()
    assert np.allclose(rho, ref, atol=1e-9)
    assert np.allclose(
        fresnel_reflectance(np.array([1.0]), complex(2.76, 3.84)),
        ((2.76 - 1) ** 2 + 3.84**2) / ((2.76 + 1) ** 2 + 3.84**2),
    )
    assert np.allclose(fresnel_reflectance(np.array([0.05]), 1 / 1.5), 1.0)  # total internal reflection


# ---------------------------------------------------------------- physics with the priors


class _Priors:
    """Priors of a frame, with normals expressed in each pixel's ray frame (where the AOLP's pi ambiguity
    is the azimuth flip (x, y, z) -> (-x, -y, z))."""

    def __init__(self, frame, eta):
        H, W = frame.depth.shape
        vd = view_directions(torch.from_numpy(frame.K).float()[None], H, W)
        self.res = PolarPriors()(torch.from_numpy(frame.quad)[None], eta, vd)
        local = lambda n: rotate_to_optical_axis(torch.as_tensor(n, dtype=torch.float32)[None], vd)[0].numpy()
        self.gt = local(frame.normals)
        self.nd = local(self.res.normals_diffuse[0])
        self.ns = [
            local(self.res.normals_specular1[0]),
            local(self.res.normals_specular2[0]),
        ]
        self.zenith = np.degrees(np.arccos(np.clip(-self.gt[2], 0, 1)))

    def err_d(self):
        return np.minimum(angle_deg(self.nd, self.gt), angle_deg(flip_azimuth(self.nd), self.gt))

    def err_s(self):
        return np.minimum.reduce([angle_deg(f(c), self.gt) for c in self.ns for f in (lambda x: x, flip_azimuth)])

    def err_azimuth_s(self):
        az = lambda n: np.arctan2(n[1], n[0])
        return np.degrees(np.abs((az(self.ns[0]) - az(self.gt) + np.pi / 2) % np.pi - np.pi / 2))


SPHERE_POSE = (np.eye(3), np.array([0.0, 0.0, 0.3]))


def _diffuse_dominant(frame, eta):
    """Priors of a frame, its polarised diffuse and specular parts, and where the diffuse one dominates."""
    c = frame.components
    pol_d = c["diffuse"].mean(0) * c["diffuse_dolp"]
    pol_s = c["specular"].mean(0) * c["specular_dolp"]
    pr = _Priors(frame, eta)
    return pr, pol_d, pol_s, frame.mask_visib & (pol_d > 3 * pol_s) & (pr.zenith > 30)


def test_render_then_priors_exact_without_noise(sphere_path):
    """Conventions: a purely diffuse (or real-index specular) render inverts to the true normal."""
    diffuse = object_from_mesh(sphere_path, "sphere", Material("diffuse", eta=1.5, specular=0.0))
    f = render_frame(diffuse, seed=0, camera=SMALL, config=CLEAN, pose=SPHERE_POSE)
    pr = _Priors(f, 1.5)
    sel = f.mask_visib & (pr.zenith > 5)
    assert np.median(pr.err_d()[sel]) < 0.1
    metal = object_from_mesh(sphere_path, "sphere", Material("metal", eta=2.75, ior=2.75))
    f = render_frame(
        metal,
        seed=0,
        camera=SMALL,
        config=CLEAN,
        pose=SPHERE_POSE,
        return_components=True,
    )
    pr = _Priors(f, 2.75)
    sel = f.mask_visib & (pr.zenith > 5) & (f.components["specular_dolp"] < 0.9)  # away from Brewster's flat top
    assert np.median(pr.err_s()[sel]) < 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_diffuse_priors_match_where_diffuse_dominates(sphere_path, seed):
    """Noisy 8-bit render with a specular lobe: n_d is right where the polarised diffuse part dominates."""
    plastic = object_from_mesh(sphere_path, "sphere", Material("diffuse", eta=1.5, specular=0.3, roughness=0.1))
    f = render_frame(
        plastic,
        seed=seed,
        camera=SMALL,
        config=SceneConfig(num_clutter=(0, 0)),
        pose=SPHERE_POSE,
        return_components=True,
    )
    pr, pol_d, pol_s, dom = _diffuse_dominant(f, 1.5)
    assert dom.sum() > 200
    err = pr.err_d()
    assert np.median(err[dom]) < 12.0
    # where the specular polarisation is the stronger part, n_d is clearly worse (mixed polarisation)
    spec = f.mask_visib & (pol_s > pol_d) & (pr.zenith > 30)
    assert spec.sum() > 30  # (35 and 46 pixels for these seeds)
    assert np.median(err[spec]) > 2 * np.median(err[dom])


@pytest.mark.parametrize("seed", [0, 1])
def test_zoo_diffuse_priors(small_camera, seed):
    """Same check on the zoo teapot (glossy ceramic) in cluttered scenes."""
    f = render_frame("teapot", seed=seed, camera=small_camera.scaled(1.5), return_components=True)
    pr, _, _, dom = _diffuse_dominant(f, 1.54)
    assert dom.sum() > 300
    assert np.median(pr.err_d()[dom]) < 12.0


def test_metal_specular_priors(sphere_path):
    """Stainless steel rendered with its complex index; the priors use the paper's real 2.75."""
    steel = object_from_mesh(sphere_path, "sphere", Material("metal", eta=2.75, ior=complex(2.76, 3.84)))
    f = render_frame(
        steel,
        seed=0,
        camera=SMALL,
        config=SceneConfig(num_clutter=(0, 0)),
        pose=SPHERE_POSE,
    )
    pr = _Priors(f, 2.75)
    sel = f.mask_visib & (pr.zenith > 20)
    assert np.median(pr.err_azimuth_s()[sel]) < 3.0  # azimuth from AOLP - 90 deg
    assert np.median(pr.err_s()[sel]) < 20.0  # zenith: model mismatch (complex vs real index)
    assert np.median(pr.err_d()[sel]) > 40.0  # the diffuse prior is wrong on metal


@pytest.mark.parametrize("name", ["fork", "knife", "bottle"])
def test_dolp_margin_over_background(name):
    f = render_frame(name, seed=6, camera=SMALL.scaled(1.5))
    rho = dolp(stokes_from_intensities(torch.from_numpy(f.quad)[None]))[0].mean(0).numpy()
    obj_rho = np.median(rho[f.mask_visib])
    bg_rho = np.median(rho[~f.mask])
    assert obj_rho > 2.0 * bg_rho and obj_rho - bg_rho > 0.03, (obj_rho, bg_rho)
    assert bg_rho < 0.05  # the background is a low-polarisation diffuse surface


def test_raw_mosaic_output():
    from pppkit.polar import demosaic
    from pppkit.sim import Camera

    cam = Camera(152, 128, 87.86, 87.87, 75.8, 62.7)
    f = render_frame("cup", seed=0, camera=cam, config=SceneConfig(mosaic="rgb"))
    assert f.raw.shape == (128, 152) and f.raw.dtype == np.float32
    assert np.allclose(np.round(f.raw * 255) / 255, f.raw)
    # the layout, written out independently: 2x2 polariser blocks [[90, 45], [135, 0]] (degrees), the
    # blocks in RGGB order inside a 4x4 cell; each raw pixel is exactly that (angle, colour) sample
    angle_of = {(0, 0): 90, (0, 1): 45, (1, 0): 135, (1, 1): 0}
    colour_of = {(0, 0): "R", (0, 1): "G", (1, 0): "G", (1, 1): "B"}
    reference = np.empty_like(f.raw)
    for y in range(128):
        for x in range(152):
            a = (0, 45, 90, 135).index(angle_of[y % 2, x % 2])
            c = "RGB".index(colour_of[(y // 2) % 2, (x // 2) % 2])
            reference[y, x] = f.quad[a, c, y, x]
    np.testing.assert_array_equal(f.raw, reference)
    # each raw pixel is one (angle, colour) sample of the quadruplet; demosaicing gives it back roughly
    raw8 = torch.from_numpy(np.round(f.raw * 255).astype(np.uint8))[None, None]
    back = demosaic(raw8, "rgb")[0].numpy() / 255.0
    assert back.shape == f.quad.shape
    assert np.median(np.abs(back - f.quad)) < 0.05
    with pytest.raises(ValueError, match="multiples"):
        render_frame("cup", seed=0, camera=SMALL, config=SceneConfig(mosaic="rgb"))


def test_rendering_restores_blas_and_torch_threads():
    from threadpoolctl import threadpool_info

    blas = lambda: [(p["filepath"], p["num_threads"]) for p in threadpool_info() if p["user_api"] == "blas"]
    before, torch_threads = blas(), torch.get_num_threads()
    render_frame("cup", seed=0, camera=SMALL)
    assert blas() == before and torch.get_num_threads() == torch_threads


def test_upright_rotation_geometry():
    from pppkit.sim import upright_rotation

    rng = np.random.default_rng(0)
    for _ in range(20):
        yaw, el, roll = rng.uniform(0, 2 * np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5)
        R = upright_rotation(yaw, el, roll)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
        up = R @ np.array([0.0, 0.0, 1.0])
        # the table's up leans toward the camera by the elevation and points to the image top, turned by the roll
        assert -up[2] == pytest.approx(np.sin(el))
        assert np.arctan2(up[0], -up[1]) == pytest.approx(roll)
    # yaw turns about the model's own up axis: the up axis does not move
    assert np.allclose(upright_rotation(0.3, 0.5, 0.1) @ [0, 0, 1], upright_rotation(2.0, 0.5, 0.1) @ [0, 0, 1])


def test_upright_scenes_keep_the_sampled_elevation_range():
    from pppkit.sim import SceneConfig, get_object, sample_scene

    config = SceneConfig(rotation="upright", elevation=(np.radians(20), np.radians(60)), roll=np.radians(10))
    obj = get_object("teapot")
    sines = []
    for seed in range(30):
        scene = sample_scene(obj, np.random.default_rng(seed), config=config)
        sines.append(-(scene.R @ [0.0, 0.0, 1.0])[2])
    assert np.sin(np.radians(20)) - 1e-9 <= min(sines) and max(sines) <= np.sin(np.radians(60)) + 1e-9
    assert max(sines) - min(sines) > 0.3  # the range is used, not one view
    uniform = [-(sample_scene(obj, np.random.default_rng(s)).R @ [0.0, 0.0, 1.0])[2] for s in range(30)]
    assert min(uniform) < 0.0  # uniform rotations also show the object from below
    with pytest.raises(ValueError, match="rotation"):
        SceneConfig(rotation="tabletop")


def _jumps(image: np.ndarray, mask: np.ndarray) -> int:
    """Horizontal neighbours in ``mask`` whose (3, H, W) image luminance differs by more than 30 %."""
    lum = image.mean(0)
    both = mask[:, 1:] & mask[:, :-1]
    return int((np.abs(np.diff(lum, axis=1))[both] > 0.3 * lum[:, 1:][both]).sum())


def test_the_albedo_component_is_the_texture_the_diffuse_radiance_carries():
    cup = render_frame("cup", seed=0, camera=SMALL, return_components=True)
    albedo, diffuse, m = cup.components["albedo"], cup.components["diffuse"], cup.mask_visib
    assert albedo.shape == diffuse.shape and not albedo[:, ~m].any() and bool((albedo[:, m] > 0).all())
    assert len(np.unique(albedo[0, m])) == 2  # two-colour stripes
    # dividing the albedo out leaves the smooth Fresnel-transmitted irradiance
    shading = diffuse / np.where(albedo > 0, albedo, 1.0)
    assert _jumps(diffuse, m) > 20 and _jumps(shading, m) < 0.15 * _jumps(diffuse, m)  # left: creases, the handle
    teapot = render_frame("teapot", seed=0, camera=SMALL, return_components=True)
    colour = np.asarray(get_object("teapot").material.albedo, np.float32)
    np.testing.assert_array_equal(
        teapot.components["albedo"][:, teapot.mask_visib].T, np.broadcast_to(colour, (int(teapot.mask_visib.sum()), 3))
    )


def test_the_front_reflection_of_glass_follows_the_specular_weight():
    """specular=0 leaves a transparent target only its transmitted light, whose DOLP is unchanged."""
    bottle = get_object("bottle")
    dark = replace(bottle, material=replace(bottle.material, specular=0.0))
    lit, unlit = (render_frame(o, seed=4, camera=SMALL, return_components=True) for o in (bottle, dark))
    m = lit.mask_visib
    assert lit.components["specular"][:, m].mean() > 0.01 * lit.components["diffuse"][:, m].mean()
    assert not unlit.components["specular"][:, m].any()
    np.testing.assert_array_equal(unlit.components["diffuse"], lit.components["diffuse"])
    np.testing.assert_array_equal(unlit.components["diffuse_dolp"], lit.components["diffuse_dolp"])
