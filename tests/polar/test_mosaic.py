import numpy as np
import pytest
import torch

from pppkit.polar import demosaic, mosaic


def test_mono_layout_matches_the_sensor():
    # 2×2 cell: row 0 = 90°, 45°; row 1 = 135°, 0°
    quad = torch.tensor([0.0, 45.0, 90.0, 135.0]).view(1, 4, 1, 1, 1).expand(1, 4, 1, 4, 4)
    raw = mosaic(quad, "mono")[0, 0]
    assert raw[:2, :2].tolist() == [[90.0, 45.0], [135.0, 0.0]]
    assert torch.equal(raw[2:, 2:], raw[:2, :2])


def test_rgb_layout_matches_the_sensor():
    # 4×4 cell: 2×2 blocks R G / G B, each with the mono angle layout
    angle = torch.tensor([0.0, 45.0, 90.0, 135.0]).view(1, 4, 1, 1, 1)
    colour = torch.tensor([1000.0, 2000.0, 3000.0]).view(1, 1, 3, 1, 1)
    raw = mosaic((angle + colour).expand(1, 4, 3, 8, 8), "rgb")[0, 0]
    expected = [
        [1090, 1045, 2090, 2045],
        [1135, 1000, 2135, 2000],
        [2090, 2045, 3090, 3045],
        [2135, 2000, 3135, 3000],
    ]
    assert raw[:4, :4].tolist() == expected and torch.equal(raw[4:, 4:], raw[:4, :4])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.uint8])
def test_mono_flat_images_come_back_exactly(dtype):
    quad = torch.tensor([3.0, 7.0, 11.0, 5.0]).view(1, 4, 1, 1, 1).expand(2, 4, 1, 6, 8)
    raw = mosaic(quad, "mono").to(dtype)
    out = demosaic(raw, "mono")
    assert out.shape == (2, 4, 1, 6, 8)
    assert out.dtype == (dtype if dtype.is_floating_point else torch.float32)
    assert torch.equal(out, quad.to(out.dtype))
    assert torch.equal(demosaic(raw[:, 0], "mono"), out)  # (B, H, W) accepted too


@pytest.mark.parametrize("dtype", [torch.uint8, torch.int32])
def test_rgb_flat_images_come_back_exactly(dtype):
    angle = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 4, 1, 1, 1)
    colour = torch.tensor([1.0, 2.0, 5.0]).view(1, 1, 3, 1, 1)
    quad = (angle * colour).expand(2, 4, 3, 16, 12)
    quad = quad if dtype == torch.int32 else quad.clamp(max=255)
    out = demosaic(mosaic(quad, "rgb").to(dtype), "rgb")
    assert out.shape == (2, 4, 3, 16, 12) and out.dtype == torch.float32
    assert torch.equal(out, quad.float())


def _smooth(h: int, w: int, channels: int) -> torch.Tensor:
    y, x = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    base = 1.0 + 0.3 * torch.sin(x / 9.0) + 0.2 * torch.cos(y / 11.0)
    angle = torch.tensor([1.0, 1.4, 1.8, 1.2], dtype=torch.float64).view(1, 4, 1, 1, 1)
    colour = torch.tensor([1.0, 0.8, 0.6], dtype=torch.float64)[:channels].view(1, 1, channels, 1, 1)
    return base * angle * colour


def test_smooth_images_within_interpolation_error():
    # bilinear error bound h²/8·|f''| with sample spacing h = 2 (mono) or 4 (rgb, per colour)
    quad = _smooth(64, 64, 1)
    out = demosaic(mosaic(quad, "mono"), "mono")
    bound_mono = 4 / 8 * (0.3 / 81 + 0.2 / 121) * 1.8
    assert (out - quad)[..., 1:-1, 1:-1].abs().max() < bound_mono
    quad = _smooth(64, 64, 3)
    raw = (mosaic(quad, "rgb") * 10000).round().to(torch.int32)
    out = demosaic(raw, "rgb").double() / 10000
    bound_rgb = 16 / 8 * (0.3 / 81 + 0.2 / 121) * 1.8 * 2  # two bilinear stages (Bayer, then polariser grid)
    assert (out - quad)[..., 4:-4, 4:-4].abs().max() < bound_rgb


def test_errors():
    with pytest.raises(ValueError, match="multiples of 2"):
        demosaic(torch.rand(1, 5, 4), "mono")
    with pytest.raises(ValueError, match="multiples of 4"):
        demosaic(torch.zeros(1, 6, 8, dtype=torch.uint8), "rgb")
    with pytest.raises(TypeError, match="integer"):
        demosaic(torch.rand(1, 8, 8), "rgb")
    with pytest.raises(ValueError, match=r"\[0, 65535\]"):
        demosaic(torch.full((1, 8, 8), 70000, dtype=torch.int32), "rgb")
    with pytest.raises(ValueError, match="pattern"):
        demosaic(torch.rand(1, 8, 8), "bayer")
    with pytest.raises(ValueError, match=r"quad must be \(B, 4, 3, H, W\)"):
        mosaic(torch.rand(1, 4, 1, 8, 8), "rgb")
    with pytest.raises(ValueError, match="raw must be"):
        demosaic(torch.rand(8, 8), "mono")
    with pytest.raises(TypeError, match="real"):
        demosaic(torch.zeros(1, 8, 8, dtype=torch.bool), "mono")


# ---- integer frames of any bit depth, against a numpy reference written from the layout definition:
# 2×2 polariser cell: row 0 = 90°, 45°; row 1 = 135°, 0°. Colour: 2×2 blocks R G / G B, each block a
# polariser cell. Each angle's samples are interpolated bilinearly on their own lattice; in colour, each
# angle's half-resolution image is an RGGB Bayer image demosaiced bilinearly first.

CELL = {(0, 0): 2, (0, 1): 1, (1, 0): 3, (1, 1): 0}  # (row, col) in the cell -> index of 0/45/90/135°
RGGB = {(0, 0): 0, (0, 1): 1, (1, 0): 1, (1, 1): 2}  # (row, col) of the 2×2 block -> R, G, B


def _lerp_axis(values, known, axis):
    """Linear interpolation along ``axis`` from the rows where ``known`` (1-D bool) is true; beyond the
    last known row the nearest one (the edge rule of pppkit's normalised interpolation)."""
    values = np.moveaxis(values, axis, 0)
    idx = np.flatnonzero(known)
    out = np.empty_like(values)
    for r in range(values.shape[0]):
        lo, hi = idx[idx <= r], idx[idx >= r]
        if lo.size and hi.size:
            a, b = lo[-1], hi[0]
            out[r] = values[a] if a == b else (values[a] * (b - r) + values[b] * (r - a)) / (b - a)
        else:
            out[r] = values[(lo if lo.size else hi)[-1 if lo.size else 0]]
    return np.moveaxis(out, 0, axis)


def _lattice_fill(image, r0, c0, step):
    """Bilinear fill of ``image`` from its samples at rows r0::step, cols c0::step."""
    h, w = image.shape
    rows = np.zeros(h, bool)
    rows[r0::step] = True
    cols = np.zeros(w, bool)
    cols[c0::step] = True
    return _lerp_axis(_lerp_axis(image, cols, 1), rows, 0)


def _bayer_bilinear(sub):
    """RGGB bilinear demosaicing (R and B on their square lattices, G the mean of its 4 neighbours,
    mirrored at the border)."""
    out = np.empty(sub.shape + (3,))
    out[..., 0] = _lattice_fill(sub, 0, 0, 2)
    out[..., 2] = _lattice_fill(sub, 1, 1, 2)
    g = sub.copy()
    pad = np.pad(sub, 1, mode="reflect")
    cross = (pad[:-2, 1:-1] + pad[2:, 1:-1] + pad[1:-1, :-2] + pad[1:-1, 2:]) / 4
    rb = np.zeros(sub.shape, bool)
    rb[0::2, 0::2] = rb[1::2, 1::2] = True
    g[rb] = cross[rb]
    out[..., 1] = g
    return out


def reference_demosaic(counts, pattern):
    """(H, W) float counts -> (4, C, H, W) by the layout definition above."""
    h, w = counts.shape
    C = 1 if pattern == "mono" else 3
    out = np.zeros((4, C, h, w))
    for (i, j), a in CELL.items():
        sub = counts[i::2, j::2]
        colours = sub[..., None] if pattern == "mono" else _bayer_bilinear(sub)
        for c in range(C):
            full = np.zeros((h, w))
            full[i::2, j::2] = colours[..., c]
            out[a, c] = _lattice_fill(full, i, j, 2)
    return out


def reference_mosaic(angle_colour_values):
    """(4, 3, H, W) -> (H, W) raw colour frame sampled by the layout definition."""
    _, _, h, w = angle_colour_values.shape
    raw = np.zeros((h, w), angle_colour_values.dtype)
    for y in range(h):
        for x in range(w):
            raw[y, x] = angle_colour_values[CELL[(y % 2, x % 2)], RGGB[((y // 2) % 2, (x // 2) % 2)], y, x]
    return raw


def test_reference_layout_agrees_with_the_sensor_cell_written_out():
    # the 4×4 colour-polariser cell written out by hand: colour*1000 + angle in degrees
    values = np.array([1000, 2000, 3000])[None, :, None, None] + np.array([0, 45, 90, 135])[:, None, None, None]
    raw = reference_mosaic(np.broadcast_to(values, (4, 3, 4, 4)))
    assert raw.tolist() == [
        [1090, 1045, 2090, 2045],
        [1135, 1000, 2135, 2000],
        [2090, 2045, 3090, 3045],
        [2135, 2000, 3135, 3000],
    ]


CASES = [
    (np.uint8, 8, "low"),
    (np.uint8, 6, "high"),
    (np.uint16, 16, "low"),
    (np.uint16, 12, "low"),
    (np.uint16, 12, "high"),
    (np.uint16, 10, "high"),
    (np.uint16, 10, "low"),
]


@pytest.mark.parametrize("pattern", ["mono", "rgb"])
@pytest.mark.parametrize(("dtype", "bits", "align"), CASES)
def test_integer_frames_match_the_numpy_reference(pattern, dtype, bits, align):
    rng = np.random.default_rng(bits)
    counts = rng.integers(0, 2**bits, size=(24, 32))
    counts[0, 0], counts[1, 1] = 0, 2**bits - 1  # both ends of the range
    word = 8 if dtype == np.uint8 else 16
    raw = (counts << (word - bits if align == "high" else 0)).astype(dtype)
    out = demosaic(torch.from_numpy(raw)[None], pattern, bits=bits, align=align)[0].double().numpy()
    ref = reference_demosaic(counts.astype(np.float64), pattern)
    assert out.shape == ref.shape
    if pattern == "mono":
        np.testing.assert_allclose(out, ref, rtol=0, atol=1e-3)
    else:  # OpenCV rounds its Bayer output to the integer word
        tol = 0.5 / 2 ** (word - bits if align == "high" else 0) + 1e-3
        np.testing.assert_allclose(out, ref, rtol=0, atol=tol)
        # at every site the sampled colour and angle come back exactly (the layout itself)
        for y in range(24):
            for x in range(32):
                assert out[CELL[(y % 2, x % 2)], RGGB[((y // 2) % 2, (x // 2) % 2)], y, x] == counts[y, x]


def test_sensor_counts_and_bit_depth_errors():
    from pppkit.polar import sensor_counts

    u16 = torch.tensor([0, 1, 4095], dtype=torch.int32).to(torch.uint16)
    assert sensor_counts(u16, bits=12).tolist() == [0.0, 1.0, 4095.0]
    assert sensor_counts(u16).tolist() == [0.0, 1.0, 4095.0]  # bits=None: the whole word
    raw = torch.full((1, 8, 8), 4096, dtype=torch.int32).to(torch.uint16)
    with pytest.raises(ValueError, match=r"\[0, 4095\] for bits=12, align='low'.*align='high'"):
        demosaic(raw, "rgb", bits=12)
    with pytest.raises(ValueError, match=r"bits must be an int in \[1, 16\]"):
        demosaic(raw, "mono", bits=17)
    with pytest.raises(ValueError, match=r"bits must be an int in \[1, 8\]"):
        demosaic(torch.zeros(1, 8, 8, dtype=torch.uint8), "rgb", bits=12)
    with pytest.raises(ValueError, match="align must be one of"):
        demosaic(raw, "rgb", bits=16, align="msb")
    with pytest.raises(TypeError, match="bits and align describe integer"):
        demosaic(torch.rand(1, 8, 8), "mono", bits=12)
    with pytest.raises(ValueError, match="non-negative"):
        demosaic(torch.full((1, 8, 8), -1, dtype=torch.int32), "mono")
    with pytest.raises(TypeError, match="integer tensor"):
        sensor_counts(torch.rand(3))


@pytest.mark.parametrize("pattern", ["mono", "rgb"])
def test_uint16_frames_agree_with_polanalyser(pattern):
    # an established implementation of the same sensors (IMX250MZR / MYR), where it has the same
    # support: away from the border, and within its integer rounding (two OpenCV stages, 1 count)
    pa = pytest.importorskip("polanalyser")
    counts = np.random.default_rng(1).integers(0, 4096, size=(32, 48)).astype(np.uint16)
    code = pa.COLOR_PolarMono if pattern == "mono" else pa.COLOR_PolarRGB
    theirs = np.stack(pa.demosaicing(counts, code)).astype(np.float64)  # (4, H, W[, 3 BGR]) at 0, 45, 90, 135°
    theirs = theirs[:, None] if pattern == "mono" else theirs[..., ::-1].transpose(0, 3, 1, 2)
    ours = demosaic(torch.from_numpy(counts)[None], pattern, bits=12)[0].double().numpy()
    np.testing.assert_allclose(ours[..., 4:-4, 4:-4], theirs[..., 4:-4, 4:-4], rtol=0, atol=1.0)


def test_mono_float_demosaic_is_differentiable():
    raw = torch.rand(1, 4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda r: demosaic(r, "mono"), (raw,))
