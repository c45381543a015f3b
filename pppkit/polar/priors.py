"""PolarPriors: polarisation quadruplet -> intensity, AOLP, DOLP and the three physical normal maps."""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import NamedTuple

import torch
from torch import Tensor, nn

from pppkit._checks import check_floating, check_shape

from ._math import as_eta
from .fresnel import _check_interfaces, _diffuse_equivalent_dolp
from .normals import _check_dirs, _normals_from_angles
from .stokes import (
    DEFAULT_ANGLES,
    _angle_key,
    _design,
    _is_default,
    aolp,
    dolp,
    stokes_from_intensities,
)

__all__ = ["COMPILE_MIN_PIXELS", "PROJECTIONS", "REC709_WEIGHTS", "PolarPriors", "PolarPriorsResult"]

COMPILE_MIN_PIXELS = 1 << 18
"""With ``compile=None``, inputs with at least this many pixels (B·H·W) use the torch.compile'd kernel."""

PROJECTIONS = ("perspective", "orthographic")
"""How PolarPriors measures the zenith: from each pixel's viewing ray, or from the optical axis."""

REC709_WEIGHTS: tuple[float, float, float] = (0.2126, 0.7152, 0.0722)
"""Luminance weights of linear RGB (ITU-R BT.709), the default for C = 3."""


class PolarPriorsResult(NamedTuple):
    """Output of PolarPriors.

    Attributes:
        intensity: (B, C, H, W) unpolarised intensity S0/2 per colour channel.
        aolp: (B, 1, H, W) AOLP in [0, π) of the luminance ((B, C, H, W) when per_channel).
        dolp: (B, 1, H, W) DOLP in [0, 1] of the luminance ((B, C, H, W) when per_channel).
        normals_diffuse: (B, 3, H, W) diffuse normal prior n_d.
        normals_specular1: (B, 3, H, W) specular prior n_s1 (zenith below Brewster's angle).
        normals_specular2: (B, 3, H, W) specular prior n_s2 (zenith above Brewster's angle).
    """

    intensity: Tensor
    aolp: Tensor
    dolp: Tensor
    normals_diffuse: Tensor
    normals_specular1: Tensor
    normals_specular2: Tensor

    @property
    def normals(self) -> Tensor:
        """(B, 9, H, W): the three normal maps concatenated (n_d, n_s1, n_s2)."""
        return torch.cat([self.normals_diffuse, self.normals_specular1, self.normals_specular2], dim=1)


class PolarPriors(nn.Module):
    """Physical priors of PPP-Net from a polarisation quadruplet (no learnable parameters).

    Stokes by least squares, AOLP/DOLP, and the diffuse and two specular normal maps by
    inverting the Fresnel DOLP with the refractive index η. The polarisation is computed on the
    luminance (Stokes vectors are linear, so this is the Stokes vector of the luminance); with
    ``per_channel=True`` AOLP and DOLP are returned per colour channel (normals still come from
    the luminance). ``projection`` says how the zenith is measured: ``"perspective"`` (default)
    from each pixel's viewing ray when ``view_dirs`` are given (the normal is then rotated from the
    optical axis onto the ray) and from the optical axis without them; ``"orthographic"`` from the
    optical axis for every pixel, the classical assumption of shape from polarisation, whatever
    ``view_dirs`` are passed (so a model that always passes its rays switches by this argument).

    Input values: intensities must be linear in the light, at any scale. AOLP, DOLP and the
    normals are scale-free (ratios of Stokes components), so 0-1 floats, 0-255 floats of an 8-bit
    camera or raw 16-bit counts give the same ones; only ``intensity`` scales with the input.
    Negative intensities (dark-frame subtraction, noise) are used as they are, not clipped; a
    pixel whose luminance ``S0`` is <= 0 gets DOLP 0 and AOLP 0 (its diffuse prior faces the
    camera), and DOLP is clipped to [0, 1]. Non-finite values are not checked here (a check
    would cost a device sync per call): a NaN or inf intensity makes that pixel's intensity
    non-finite, and its DOLP and normals too (a luminance of -inf reads as a dark pixel: DOLP 0),
    and leaves every other pixel unchanged (each pixel is computed on its own).
    pppkit's readers refuse frames with non-finite pixels (:func:`pppkit.data.read_image`) and
    training stops at a non-finite loss (:class:`pppkit.training.FiniteGuard`).

    Transparent bodies: light seen through glass crossed ``k`` surfaces (2 for a solid body of
    revolution, 4 for a thin-walled vessel such as a bottle), each polarising it like one diffuse
    exit, so its DOLP is dolp_transmitted, far above the diffuse curve. ``interfaces`` (per sample)
    makes the diffuse branch invert that model instead (``ρ_d = tanh(atanh(ρ) / k)``, then the
    diffuse inverse); ``k = 1`` is the diffuse model itself, bit for bit. The specular branches and
    the returned DOLP do not change.

    Args:
        per_channel: return AOLP and DOLP per colour channel.
        angles: polariser angle of each quadruplet channel (radians); see stokes.mirror_angles.
        luminance_weights: per-channel weights of the luminance; default Rec. 709 for C = 3,
            the plain mean for other C.
        compile: run the math through ``torch.compile`` (one fused loop, several times faster
            on CPU). None (default): compile for inputs of at least COMPILE_MIN_PIXELS pixels that
            need no gradient through ``quad`` (the first call compiles, tens of seconds; a second shape
            once more, shape-generic);
            ``PPPKIT_COMPILE=0`` in the environment turns that off. The eager path computes the same.
        projection: ``"perspective"`` or ``"orthographic"`` (see above).
        transmitted: use the ``interfaces`` given to :meth:`forward` (the transmitted model of
            transparent objects); False ignores them, so every object gets the single-interface
            diffuse model (the baseline the transmitted model is measured against).

    Example:
        >>> quad = torch.rand(2, 4, 3, 8, 8)
        >>> out = PolarPriors()(quad, eta=1.5)
        >>> out.intensity.shape, out.aolp.shape, out.normals.shape
        (torch.Size([2, 3, 8, 8]), torch.Size([2, 1, 8, 8]), torch.Size([2, 9, 8, 8]))
    """

    def __init__(
        self,
        per_channel: bool = False,
        *,
        angles: Sequence[float] = DEFAULT_ANGLES,
        luminance_weights: Sequence[float] | None = None,
        compile: bool | None = None,
        projection: str = "perspective",
        transmitted: bool = True,
    ) -> None:
        super().__init__()
        self.transmitted = bool(transmitted)
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        self.projection = projection
        self.per_channel = bool(per_channel)
        self.angles = _angle_key(angles)
        stokes_from_intensities(torch.zeros(1, len(self.angles), 1), self.angles)  # validates the set
        self.luminance_weights = None if luminance_weights is None else tuple(float(w) for w in luminance_weights)
        self.compile = compile

    def _weights(self, channels: int, like: Tensor) -> Tensor:
        if self.luminance_weights is not None:
            if len(self.luminance_weights) != channels:
                raise ValueError(
                    f"luminance_weights has {len(self.luminance_weights)} entries, quad has {channels} channels"
                )
            w = self.luminance_weights
        elif channels == 3:
            w = REC709_WEIGHTS
        else:
            w = (1.0 / channels,) * channels
        return torch.tensor(w, device=like.device, dtype=like.dtype)

    def luminance(self, images: Tensor) -> Tensor:
        """The luminance ``(B, 1, H, W)`` of ``(B, C, H, W)`` images with this module's channel weights.

        The luminance the DOLP and AOLP are measured on: ``luminance(result.intensity)`` is the
        intensity that goes with ``result.dolp`` (e.g. the ``intensity`` of a mixed-model
        :func:`~pppkit.polar.estimate_refractive_index`).

        Example:
            >>> PolarPriors().luminance(torch.ones(1, 3, 2, 2)).shape
            torch.Size([1, 1, 2, 2])
        """
        check_floating(check_shape(images, "images", ("B", "C", "H", "W")), "images")
        w = self._weights(images.shape[1], images)
        return (images * w.view(1, -1, 1, 1)).sum(1, keepdim=True)

    def forward(
        self,
        quad: Tensor,
        eta: float | Tensor,
        view_dirs: Tensor | None = None,
        interfaces: int | Tensor | None = None,
    ) -> PolarPriorsResult:
        """Compute the priors.

        Args:
            quad: (B, N, C, H, W) linear images behind the polarisers (N = 4: 0, 45, 90, 135°);
                channel-last input (more than 4 "channels" and a width of at most 4) is refused.
            eta: refractive index > 1: float or (B,).
            view_dirs: (B, 3, H, W) unit viewing rays (view_directions of the image's or ROI's
                intrinsics); None = orthographic. Checked, then not used, with ``projection="orthographic"``.
            interfaces: surfaces the light crossed, per sample, for the diffuse branch: an int >= 1
                or an integer (B,) tensor (the sample key ``interfaces``); None or 1 = the diffuse
                (single-interface) model, 4 = seen through a thin-walled glass vessel.

        Returns:
            PolarPriorsResult.
        """
        if not isinstance(quad, Tensor) or not quad.is_floating_point():
            raise TypeError("quad must be a floating-point Tensor")
        if quad.ndim != 5 or quad.shape[1] != len(self.angles):
            raise ValueError(f"quad must be (B, {len(self.angles)}, C, H, W), got {tuple(quad.shape)}")
        b, _, c, h, w = quad.shape
        if c > 4 and w <= 4:  # e.g. (B, 4, H, W, 3): it would pass as H colour channels of width 3
            raise ValueError(
                f"quad must be (B, {len(self.angles)}, C, H, W), got {tuple(quad.shape)}: it looks channel-last "
                f"(B, N, H, W, C) with C = {w}; pass quad.permute(0, 1, 4, 2, 3)"
            )
        if view_dirs is not None:
            _check_dirs(view_dirs, (b, 3, h, w))
            if self.projection == "orthographic":
                view_dirs = None
        eta = as_eta(eta, quad[:, 0, 0])
        interfaces = _as_interfaces(interfaces if self.transmitted else None, b, quad)
        weights = self._weights(c, quad)
        pinv = None if _is_default(self.angles) else _design(self.angles)[1].to(device=quad.device, dtype=quad.dtype)
        needs_grad = torch.is_grad_enabled() and any(
            isinstance(x, Tensor) and x.requires_grad for x in (quad, eta, view_dirs)
        )
        args = (quad, weights, pinv, eta, view_dirs, self.per_channel, interfaces)
        kernel = self._select_kernel(quad, needs_grad)
        if kernel is _priors_kernel:
            return PolarPriorsResult(*kernel(*args))
        return self._run_compiled(kernel, args, needs_grad)

    def _run_compiled(
        self, kernel: Callable[..., tuple[Tensor, ...]], args: tuple, needs_grad: bool
    ) -> PolarPriorsResult:
        """The compiled kernel, falling back to eager (for good) when compilation fails.

        Kept out of :meth:`forward`, whose eager path then has no try-block (TorchScript has none).
        """
        _announce_compilation()
        try:
            # without inputs that need gradients, one compiled graph serves training and evaluation
            with torch.set_grad_enabled(needs_grad):
                return PolarPriorsResult(*kernel(*args))
        except Exception as err:  # noqa: BLE001 -- no C++ toolchain, unsupported backend...: eager computes the same
            warnings.warn(f"PolarPriors: torch.compile failed ({type(err).__name__}: {err}); using eager", stacklevel=3)
            self.compile = False
            return PolarPriorsResult(*_priors_kernel(*args))

    def _select_kernel(self, quad: Tensor, needs_grad: bool) -> Callable[..., tuple[Tensor, ...]]:
        """The compiled kernel where it pays (large inputs, no autograd through the priors), else eager."""
        if torch.compiler.is_exporting():  # the exported graph holds the plain ops (and no size threshold)
            return _priors_kernel
        use = self.compile
        if use is None:
            use = quad[:, 0, 0].numel() >= COMPILE_MIN_PIXELS and not needs_grad and _compile_enabled()
        if not use:
            return _priors_kernel
        return _compiled_kernel()


_LOG = logging.getLogger(__name__)


@lru_cache(maxsize=1)
def _announce_compilation() -> None:
    """Log once per process, before the first compiled call, that it stalls while inductor compiles."""
    _LOG.info(
        "PolarPriors: compiling the priors kernel with torch.compile; the first call takes ~10 s "
        "(once per process and input shape; PPPKIT_COMPILE=0 or compile=False runs eager)"
    )


@lru_cache(maxsize=1)
def _compiled_kernel() -> Callable[..., tuple[Tensor, ...]]:
    """One compiled kernel per process, shared by all instances (modules stay picklable); a
    second input shape recompiles once, shape-generic."""
    # inductor writes a value to memory once it is read more than 4 times (12 loads accumulated on
    # CPU); here every such value (Stokes, DOLP, angles) is cheap to recompute in registers, and
    # inlining them leaves ONE loop over the pixels: the quadruplet read once, only outputs written
    return torch.compile(_priors_kernel, options={"realize_reads_threshold": 100, "realize_acc_reads_threshold": 100})


def _as_interfaces(interfaces: int | Tensor | None, batch: int, like: Tensor) -> float | Tensor | None:
    """Checked interface counts: None for the diffuse model everywhere, else a float or a (B, 1, 1) tensor of ``like``'s dtype."""
    if interfaces is None:
        return None
    if not isinstance(interfaces, Tensor):
        k = _check_interfaces(interfaces)
        return None if k == 1 else float(k)
    if interfaces.is_floating_point() or interfaces.is_complex() or interfaces.dtype == torch.bool:
        raise TypeError(f"interfaces must be an integer tensor (the number of surfaces), got {interfaces.dtype}")
    if interfaces.shape != (batch,):
        raise ValueError(
            f"interfaces must be an int or a ({batch},) tensor, one count per sample, got {tuple(interfaces.shape)}"
        )
    # a value check reads the data: not traced under torch.export / torch.compile (see as_eta)
    if not torch.compiler.is_compiling() and not bool((interfaces >= 1).all()):
        raise ValueError(
            f"interfaces must be >= 1 (1 = diffuse, 4 = thin-walled glass), got min {int(interfaces.min())}"
        )
    return interfaces.to(device=like.device, dtype=like.dtype).view(batch, 1, 1)


def _compile_enabled() -> bool:
    return os.environ.get("PPPKIT_COMPILE", "1") not in ("0", "false", "False")


def _priors_kernel(
    quad: Tensor,
    weights: Tensor,
    pinv: Tensor | None,
    eta: float | Tensor,
    view_dirs: Tensor | None,
    per_channel: bool,
    interfaces: float | Tensor | None = None,
) -> tuple[Tensor, ...]:
    """Pure tensor math of PolarPriors (one fused loop under torch.compile)."""

    def stack(parts: list[Tensor]) -> Tensor:  # torch.stack(parts, dim=1)
        if not torch.compiler.is_compiling():
            return torch.stack(parts, dim=1)
        # inductor writes a stack to memory; a select by index stays elementwise (and exact), so
        # its consumers compute it inline in their own loop
        k = torch.arange(len(parts), device=parts[0].device).view(1, -1, *(1,) * (parts[0].ndim - 1))
        out = parts[-1].unsqueeze(1)
        for i in range(len(parts) - 2, -1, -1):
            out = torch.where(k == i, parts[i].unsqueeze(1), out)
        return out

    def to_stokes(x: Tensor) -> Tensor:  # (B, N, ...) -> (B, 3, ...)
        if pinv is None:  # closed form for 0/45/90/135
            i0, i45, i90, i135 = x.unbind(1)
            return stack([0.5 * (i0 + i45 + i90 + i135), i0 - i90, i45 - i135])
        return torch.einsum("kn,bn...->bk...", pinv, x)

    def weighted(x: Tensor) -> Tensor:  # Σ_c w_c x[:, :, c], unrolled so that it fuses elementwise
        parts = x.unbind(2)
        out = parts[0] * weights[0]
        for c in range(1, len(parts)):
            out = out + parts[c] * weights[c]
        return out

    if per_channel:
        stokes = to_stokes(quad)  # (B, 3, C, H, W)
        intensity = 0.5 * stokes[:, 0]
        aolp_out, dolp_out = aolp(stokes), dolp(stokes)
        lum = weighted(stokes)  # Stokes vectors are linear: the luminance's Stokes vector
    else:
        if pinv is None:  # S0 / 2 = the mean of the four images
            if torch.compiler.is_compiling():
                # one (B, H, W) piece per channel: fused into the loop that reads the quadruplet for the luminance
                intensity = torch.stack([0.25 * quad[:, :, c].sum(1) for c in range(quad.shape[2])], dim=1)
            else:
                i0, i45, i90, i135 = quad.unbind(1)
                intensity = 0.25 * (i0 + i45 + i90 + i135)
        else:
            intensity = torch.einsum("n,bn...->b...", 0.5 * pinv[0], quad)
        lum = to_stokes(weighted(quad))  # luminance first: one Stokes vector per pixel
    phi, rho = aolp(lum), dolp(lum)
    rho_d = None if interfaces is None else _diffuse_equivalent_dolp(rho, eta, interfaces)
    n_d, n_s1, n_s2 = _normals_from_angles(torch.cos(phi), torch.sin(phi), rho, eta, view_dirs, rho_d)
    if not per_channel:
        aolp_out, dolp_out = phi.unsqueeze(1), rho.unsqueeze(1)
    return intensity, aolp_out, dolp_out, n_d, n_s1, n_s2
