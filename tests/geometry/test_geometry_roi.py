import kornia
import numpy as np
import pytest
import torch

from pppkit.geometry import (
    bbox_to_roi,
    coordinate_map,
    crop_roi,
    crop_roi_coverage,
    crop_roi_masked,
    dynamic_zoom_in,
    roi_intrinsics,
    roi_pixel_grid,
)

D = torch.float64


def camera(n: int) -> torch.Tensor:
    K = torch.tensor([[351.45, 0.0, 303.65], [0.0, 351.48, 251.42], [0.0, 0.0, 1.0]], dtype=D)
    return K.expand(n, 3, 3).clone()


def project(K: torch.Tensor, X: torch.Tensor) -> torch.Tensor:
    return kornia.geometry.camera.project_points(X, K[:, None])


def test_bbox_to_roi_analytic():
    center, size = bbox_to_roi(torch.tensor([[10.0, 20.0, 40.0, 20.0], [0.0, 0.0, 4.0, 8.0]]), padding=2.0)
    assert torch.equal(center, torch.tensor([[30.0, 30.0], [2.0, 4.0]]))
    assert torch.equal(size, torch.tensor([80.0, 16.0]))
    with pytest.raises(ValueError, match="bbox"):
        bbox_to_roi(torch.zeros(2, 3))


def test_dynamic_zoom_in_seeded_and_within_ranges():
    bbox = torch.tensor([[100.0, 50.0, 40.0, 80.0]], dtype=D).repeat(4000, 1)
    c1, s1 = dynamic_zoom_in(bbox, generator=torch.Generator().manual_seed(7))
    c2, s2 = dynamic_zoom_in(bbox, generator=torch.Generator().manual_seed(7))
    c3, _ = dynamic_zoom_in(bbox, generator=torch.Generator().manual_seed(8))
    assert torch.equal(c1, c2) and torch.equal(s1, s2) and not torch.equal(c1, c3)
    scale = s1 / (1.5 * 80.0)
    assert scale.min() >= 0.75 and scale.max() <= 1.25 and scale.min() < 0.76 and scale.max() > 1.24
    shift = (c1 - torch.tensor([120.0, 90.0], dtype=D)) / torch.tensor([40.0, 80.0], dtype=D)
    assert shift.abs().max() <= 0.25 and shift.abs().max() > 0.249
    assert shift.mean(0).abs().max() < 0.02  # symmetric
    # independent per box and axis
    assert abs(torch.corrcoef(torch.stack((shift[:, 0], shift[:, 1], scale)))[0, 1:]).max() < 0.1
    with pytest.raises(ValueError, match="scale"):
        dynamic_zoom_in(bbox, scale=(1.2, 0.8))


@pytest.mark.parametrize("out_size", [64, 32, 7])
def test_roi_intrinsics_consistent_with_roi_mapping(out_size):
    g = torch.Generator().manual_seed(0)
    n = 50
    K = camera(n)
    X = torch.cat(
        ((torch.rand(n, 200, 2, generator=g, dtype=D) - 0.5), 0.3 + torch.rand(n, 200, 1, generator=g, dtype=D)), dim=2
    )
    roi_center = torch.rand(n, 2, generator=g, dtype=D) * 600.0
    roi_size = 10.0 + 300.0 * torch.rand(n, generator=g, dtype=D)
    K_roi = roi_intrinsics(K, roi_center, roi_size, out_size)
    uv = project(K, X)
    # the ROI transform: invert u = c + (i + 1/2 - s/2) S / s
    ij = (uv - roi_center[:, None]) * (out_size / roi_size)[:, None, None] + 0.5 * out_size - 0.5
    assert torch.allclose(project(K_roi, X), ij, atol=1e-9)
    # the pixel grid is the same mapping: K_roi^-1 (i, j, 1) and K^-1 (u, v, 1) are the same ray
    grid = roi_pixel_grid(roi_center, roi_size, out_size)
    i = torch.arange(out_size, dtype=D)
    ij_grid = torch.stack(torch.meshgrid(i, i, indexing="xy"), 0)
    rays_roi = kornia.geometry.camera.unproject_points(
        ij_grid.flatten(1).T[None].expand(n, -1, -1), torch.ones(n, out_size**2, 1, dtype=D), K_roi[:, None]
    )
    rays_img = kornia.geometry.camera.unproject_points(
        grid.flatten(2).transpose(1, 2), torch.ones(n, out_size**2, 1, dtype=D), K[:, None]
    )
    assert torch.allclose(rays_roi, rays_img, atol=1e-9)


def test_crop_matches_projection_with_roi_intrinsics():
    """A blob rendered at the K-projection of a 3D point appears in the crop at its K_roi-projection."""
    n, H, W, s = 6, 480, 640, 64
    g = torch.Generator().manual_seed(1)
    K = camera(n)
    X = torch.cat(
        ((torch.rand(n, 1, 2, generator=g, dtype=D) - 0.5) * 0.5, 0.8 + torch.rand(n, 1, 1, generator=g, dtype=D)),
        dim=2,
    )
    uv = project(K, X)[:, 0]
    vv, uu = torch.meshgrid(torch.arange(H, dtype=D), torch.arange(W, dtype=D), indexing="ij")
    sigma = 6.0
    image = torch.exp(-((uu - uv[:, 0, None, None]) ** 2 + (vv - uv[:, 1, None, None]) ** 2) / (2 * sigma**2))[:, None]
    roi_center = uv + 20.0 * (torch.rand(n, 2, generator=g, dtype=D) - 0.5)
    roi_size = 90.0 + 60.0 * torch.rand(n, generator=g, dtype=D)
    crop = crop_roi(image, roi_center, roi_size, s)[:, 0]
    expected = project(roi_intrinsics(K, roi_center, roi_size, s), X)[:, 0]
    jj, ii = torch.meshgrid(torch.arange(s, dtype=D), torch.arange(s, dtype=D), indexing="ij")
    weight = crop / crop.sum((1, 2), keepdim=True)
    centroid = torch.stack(((weight * ii).sum((1, 2)), (weight * jj).sum((1, 2))), dim=1)
    assert torch.allclose(centroid, expected, atol=0.02)


def test_crop_identity_and_integer_slices():
    image = torch.rand(2, 3, 20, 30, generator=torch.Generator().manual_seed(2), dtype=D)
    # unit scale, ROI pixel centres on integer pixels: an exact slice in both modes
    x0, y0, s = 5, 7, 8
    center = torch.tensor([[x0 + s / 2 - 0.5, y0 + s / 2 - 0.5]], dtype=D).repeat(2, 1)
    size = torch.full((2,), float(s), dtype=D)
    for mode in ("bilinear", "nearest"):
        assert torch.allclose(
            crop_roi(image, center, size, s, mode=mode), image[..., y0 : y0 + s, x0 : x0 + s], atol=1e-12
        )
    # 2x downsampling of a linear ramp: bilinear samples exactly between pixels
    ramp = torch.arange(30, dtype=D).expand(1, 1, 20, 30)
    crop = crop_roi(ramp, torch.tensor([[14.5, 9.5]], dtype=D), torch.tensor([16.0], dtype=D), 8)
    assert torch.allclose(crop[0, 0, 0], torch.arange(8, dtype=D) * 2.0 + 7.5)


def test_crop_matches_kornia_crop_and_resize():
    image = torch.rand(3, 2, 50, 60, generator=torch.Generator().manual_seed(3))
    center = torch.tensor([[30.0, 25.0], [12.3, 40.7], [45.5, 10.2]])
    size = torch.tensor([40.0, 17.5, 33.3])
    s = 16
    # kornia's boxes are inclusive pixel positions of the corner samples: the first and last ROI pixel centres
    half = size / 2 - size / (2 * s)
    lo, hi = center - half[:, None], center + half[:, None]
    boxes = torch.stack((lo, torch.stack((hi[:, 0], lo[:, 1]), 1), hi, torch.stack((lo[:, 0], hi[:, 1]), 1)), dim=1)
    ref = kornia.geometry.transform.crop_and_resize(image, boxes, (s, s), align_corners=True)
    assert torch.allclose(crop_roi(image, center, size, s), ref, atol=1e-4)


def test_crop_outside_image_is_zero_and_keeps_dtype():
    image = torch.ones(1, 1, 10, 10, dtype=torch.float32)
    crop = crop_roi(image, torch.tensor([[0.0, 4.5]]), torch.tensor([10.0]), 10)
    assert crop.dtype == torch.float32
    assert torch.equal(crop[0, 0, :, :4], torch.zeros(10, 4)) and torch.equal(crop[0, 0, :, 6:], torch.ones(10, 4))
    with pytest.raises(ValueError, match="mode"):
        crop_roi(image, torch.zeros(1, 2), torch.ones(1), 4, mode="bicubic")
    with pytest.raises(ValueError, match="batch"):
        crop_roi(image, torch.zeros(2, 2), torch.ones(2), 4)


def test_crop_gradcheck():
    image = torch.rand(1, 1, 6, 6, dtype=D, requires_grad=True)
    center = torch.tensor([[2.3, 2.9]], dtype=D, requires_grad=True)
    size = torch.tensor([3.7], dtype=D, requires_grad=True)
    assert torch.autograd.gradcheck(lambda im, c, r: crop_roi(im, c, r, 3), (image, center, size), fast_mode=True)


def test_crop_roi_masked_does_not_bleed_background():
    H = W = 40
    vv, uu = torch.meshgrid(torch.arange(H, dtype=D), torch.arange(W, dtype=D), indexing="ij")
    valid = (((uu - 20.3) ** 2 + (vv - 18.7) ** 2) < 11.0**2)[None, None]
    normal = torch.nn.functional.normalize(torch.tensor([0.3, -0.4, -0.8], dtype=D), dim=0)
    values = torch.where(valid, normal[None, :, None, None], torch.zeros(1, 3, H, W, dtype=D))
    center, size = torch.tensor([[20.0, 19.0]], dtype=D), torch.tensor([30.0], dtype=D)
    out, out_valid = crop_roi_masked(values, valid, center, size, 17, normalize=True)
    assert torch.equal(out_valid, crop_roi(valid.to(D), center, size, 17, mode="nearest"))
    inside = out_valid[0, 0].bool()
    assert inside.sum() > 50 and (~inside).sum() > 50
    assert torch.allclose(out[0][:, inside], normal[:, None].expand(-1, int(inside.sum())), atol=1e-12)
    assert torch.equal(out[0][:, ~inside], torch.zeros(3, int((~inside).sum()), dtype=D))
    plain = crop_roi(values, center, size, 17)[0][:, inside]
    assert (plain - normal[:, None]).abs().max() > 0.05  # the plain bilinear crop does bleed
    with pytest.raises(ValueError, match="valid"):
        crop_roi_masked(values, valid[:, :, :-1], center, size, 17)


def test_crop_roi_masked_linear_field_interior_exact():
    vv, uu = torch.meshgrid(torch.arange(30, dtype=D), torch.arange(30, dtype=D), indexing="ij")
    values = torch.stack((0.01 * uu, 0.02 * vv), 0)[None]
    valid = torch.ones(1, 1, 30, 30, dtype=torch.bool)
    center, size = torch.tensor([[14.2, 15.1]], dtype=D), torch.tensor([20.0], dtype=D)
    out, ok = crop_roi_masked(values, valid, center, size, 9)
    grid = roi_pixel_grid(center, size, 9)
    assert ok.all() and torch.allclose(out, grid * torch.tensor([0.01, 0.02], dtype=D)[None, :, None, None], atol=1e-12)


def _overlap_oracle(values, valid, center, size, s):
    """Coverage and weighted means by explicit pixel-square / cell-square overlap areas (numpy, float64)."""
    v = values[0].numpy().astype(np.float64)
    m = valid[0, 0].numpy().astype(np.float64)
    H, W = m.shape
    c, side = center[0].numpy().astype(np.float64), float(size[0]) / s
    lo = c - 0.5 * s * side  # ROI's top-left corner (x, y)

    def overlap(n, start):  # (s, n): length of [start + k side, start + (k+1) side] ∩ [p - 1/2, p + 1/2]
        edges = start + side * np.arange(s + 1)
        p = np.arange(n)
        return np.clip(np.minimum(edges[1:, None], p + 0.5) - np.maximum(edges[:-1, None], p - 0.5), 0.0, None)

    ox, oy = overlap(W, lo[0]), overlap(H, lo[1])  # (s, W), (s, H)
    covered = oy @ m @ ox.T  # (s, s) pixel² inside each cell
    sums = np.einsum("iy,cyx,jx->cij", oy, v * m, ox)
    mean = np.where(covered > 0, sums / np.where(covered > 0, covered, 1.0), 0.0)
    return mean, covered / side**2


def test_coverage_of_a_stripe_a_third_of_a_cell_wide():
    # 12 x 12 image, ROI = the image, 4 x 4 cells of 3 x 3 pixels; pixel column 3 is the object's
    valid = torch.zeros(1, 1, 12, 12, dtype=torch.bool)
    valid[..., 3] = True
    values = torch.zeros(1, 2, 12, 12, dtype=D)
    values[:, 0] = 0.25
    values[:, 1] = torch.arange(12, dtype=D)[:, None]  # varies along the stripe: the row index
    center, size = torch.tensor([[5.5, 5.5]], dtype=D), torch.tensor([12.0], dtype=D)
    mean, cover = crop_roi_coverage(values, valid, center, size, 4)
    want = torch.zeros(4, 4, dtype=D)
    want[:, 1] = 1.0 / 3.0  # one of the cell's three pixel columns, whatever the sub-pixel phase
    assert torch.allclose(cover[0, 0], want, atol=1e-12)
    assert torch.allclose(mean[0, 0, :, 1], torch.full((4,), 0.25, dtype=D), atol=1e-12)
    assert torch.allclose(mean[0, 1, :, 1], torch.tensor([1.0, 4.0, 7.0, 10.0], dtype=D), atol=1e-12)
    assert (mean[0][:, :, [0, 2, 3]] == 0).all()
    # the nearest-neighbour target misses the stripe: cell 1's centre is pixel column 4
    assert (crop_roi_masked(values, valid, center, size, 4)[1] == 0).all()


def test_coverage_full_cell_and_weighted_mean_by_hand():
    valid = torch.zeros(1, 1, 8, 8, dtype=torch.bool)
    valid[..., 0:4, 0:4] = True  # cell (0, 0) fully covered
    valid[..., 4, 4:6] = True  # cell (1, 1): 2 of its 16 pixels...
    valid[..., 5, 4] = True  # ...and a third one
    values = torch.zeros(1, 3, 8, 8, dtype=D)
    values[0, :, 4, 4] = 0.9
    values[0, :, 4, 5] = 0.3
    values[0, :, 5, 4] = 0.0
    values[0, :, 6, 6] = 5.0  # not covered: must not leak in
    center, size = torch.tensor([[3.5, 3.5]], dtype=D), torch.tensor([8.0], dtype=D)
    mean, cover = crop_roi_coverage(values, valid, center, size, 2)
    assert torch.allclose(cover[0, 0], torch.tensor([[1.0, 0.0], [0.0, 3.0 / 16.0]], dtype=D), atol=1e-12)
    assert torch.allclose(mean[0, :, 1, 1], torch.full((3,), (0.9 + 0.3 + 0.0) / 3.0, dtype=D), atol=1e-12)
    # the ROI shifted by half a pixel: cell (0, 0) spans x, y in [0, 4]; the block of pixels 0..3
    # (squares [-1/2, 7/2]) gives 3.5 x 3.5 of it and pixel (4, 4) (square [7/2, 9/2]) 0.5 x 0.5
    mean, cover = crop_roi_coverage(values, valid, center + 0.5, size, 2)
    assert float(cover[0, 0, 0, 0]) == pytest.approx((3.5 * 3.5 + 0.5 * 0.5) / 16.0, abs=1e-12)


def test_coverage_matches_exact_overlap_on_subpixel_scaled_rois():
    gen = torch.Generator().manual_seed(0)
    H, W = 37, 45
    yy, xx = torch.meshgrid(torch.arange(H, dtype=D), torch.arange(W, dtype=D), indexing="ij")
    # a disc, a one-pixel line and a rim half outside the image: every coverage from 0 to 1
    valid = ((xx - 20.3) ** 2 + (yy - 15.8) ** 2 < 9.0**2) | (xx == 33) | (xx < 2)
    valid = valid[None, None]
    values = torch.rand(1, 3, H, W, generator=gen, dtype=D)
    for center, side, s in (([21.37, 17.83], 31.3, 7), ([5.1, 30.6], 23.9, 5), ([40.2, 3.3], 18.0, 9)):
        c, S = torch.tensor([center], dtype=D), torch.tensor([side], dtype=D)
        mean, cover = crop_roi_coverage(values, valid, c, S, s)
        want_mean, want_cover = _overlap_oracle(values, valid, c, S, s)
        assert np.allclose(cover[0, 0].numpy(), want_cover, atol=1e-10)
        assert np.allclose(mean[0].numpy(), want_mean, atol=1e-9)
    fractional = (cover > 0.01) & (cover < 0.99)
    assert fractional.any() and ((cover == 0) | (cover > 1e-9)).all()


def test_coverage_outside_the_image_and_normals():
    valid = torch.ones(1, 1, 6, 6, dtype=torch.bool)
    values = torch.zeros(1, 3, 6, 6, dtype=D)
    values[:, 2] = -2.0
    # the ROI's left half lies outside the image: covered area only where the image is
    center, size = torch.tensor([[-0.5, 2.5]], dtype=D), torch.tensor([6.0], dtype=D)
    mean, cover = crop_roi_coverage(values, valid, center, size, 3, normalize=True)
    assert torch.allclose(cover[0, 0], torch.tensor([[0.0, 0.5, 1.0]] * 3, dtype=D), atol=1e-12)
    n = mean[0][:, cover[0, 0] > 0]
    assert torch.allclose(n, torch.tensor([0.0, 0.0, -1.0], dtype=D)[:, None].expand_as(n), atol=1e-12)
    assert (mean[0][:, cover[0, 0] == 0] == 0).all()
    for far in ([30.0, 2.5], [-9.0, -9.0]):  # an ROI wholly outside the image covers nothing
        mean, cover = crop_roi_coverage(values, valid, torch.tensor([far], dtype=D), size, 3)
        assert (cover == 0).all() and (mean == 0).all()
    with pytest.raises(ValueError, match="valid"):
        crop_roi_coverage(values, valid[..., :-1], torch.zeros(1, 2, dtype=D), torch.ones(1, dtype=D), 3)


def test_coordinate_map_absolute_and_relative():
    H, W = 48, 64
    whole = coordinate_map(torch.tensor([[W / 2 - 0.5, H / 2 - 0.5]]), torch.tensor([float(W)]), W, (H, W))
    # an ROI equal to the image width at scale 1: absolute coordinates are (u + 0.5) / W, (v + 0.5) / H
    assert torch.allclose(whole[0, 0, 0], (torch.arange(W) + 0.5) / W)
    assert torch.allclose(whole[0, 1, 8:56, 0], (torch.arange(H) + 0.5) / H)  # rows 8..55 are v = 0..47
    center, size = torch.tensor([[100.0, 50.0], [3.0, 4.0]]), torch.tensor([32.0, 10.0])
    absolute = coordinate_map(center, size, 8, (480, 640))
    assert torch.allclose(
        absolute, (roi_pixel_grid(center, size, 8) + 0.5) / torch.tensor([640.0, 480.0])[None, :, None, None]
    )
    relative = coordinate_map(center, size, 8, (480, 640), relative=True)
    steps = (torch.arange(8) + 0.5) / 8 - 0.5
    assert torch.allclose(relative[:, 0], steps.expand(2, 8, 8)) and torch.allclose(
        relative[:, 1], steps[:, None].expand(2, 8, 8)
    )
    with pytest.raises(ValueError, match="image_size"):
        coordinate_map(center, size, 8, (0, 640))
