"""Material descriptions for the polarimetric simulator (photometric class + renderer parameters)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["MATERIAL_KINDS", "Material"]

MATERIAL_KINDS = ("diffuse", "metal", "transparent")


@dataclass(frozen=True)
class Material:
    """Photometric class and rendering parameters of an object surface.

    ``eta`` is the real refractive index handed to the physical priors (the paper's values); the
    renderer uses ``ior`` when given (complex ``n + ik`` for conductors), so a metal can be rendered
    with its true complex index while the priors keep the paper's real 2.75.

    Args:
        kind: ``"diffuse"`` (plastic/ceramic: diffuse + specular lobe), ``"metal"`` (specular only,
            reflected environment) or ``"transparent"`` (refracted background + specular reflection).
        eta: real refractive index for the priors (> 1).
        ior: index used for rendering; ``None`` means ``eta``. Complex for conductors.
        albedo: linear RGB diffuse albedo (diffuse) or reflectance tint (metal) or per-centimetre
            transmittance colour (transparent), each in [0, 1].
        texture: procedural texture multiplying ``albedo``: ``None``, ``"stripes"``, ``"checker"``,
            ``"noise"`` or ``"label"`` (a printed band about the model z axis with no rotational
            symmetry: a labelled body of revolution is not symmetric).
        specular: weight of the specular lobe of a diffuse material and of the front reflection of a
            transparent one (1 = physical Fresnel weight; 0 = none, e.g. a dark surround).
        roughness: angular blur (radians) of the environment seen in the specular lobe.

    Example:
        >>> Material("metal", eta=2.75, ior=complex(2.76, 3.84)).render_ior
        (2.76+3.84j)
        >>> Material("diffuse", eta=1.5).render_ior
        (1.5+0j)
    """

    kind: Literal["diffuse", "metal", "transparent"]
    eta: float
    ior: complex | float | None = None
    albedo: tuple[float, float, float] = (0.6, 0.6, 0.6)
    texture: str | None = None
    specular: float = 1.0
    roughness: float = 0.08

    def __post_init__(self) -> None:
        if self.kind not in MATERIAL_KINDS:
            raise ValueError(f"kind must be one of {MATERIAL_KINDS}, got {self.kind!r}")
        if not self.eta > 1.0:
            raise ValueError(f"eta must be > 1, got {self.eta}")
        if len(self.albedo) != 3 or not all(0.0 <= a <= 1.0 for a in self.albedo):
            raise ValueError(f"albedo must be 3 values in [0, 1], got {self.albedo}")
        if self.texture not in (None, "stripes", "checker", "noise", "label"):
            raise ValueError(f"texture must be None, 'stripes', 'checker', 'noise' or 'label', got {self.texture!r}")
        if self.kind != "metal" and self.ior is not None and complex(self.ior).imag != 0:
            raise ValueError(f"a complex ior is only meaningful for kind='metal', got {self.ior} for {self.kind!r}")

    @property
    def render_ior(self) -> complex:
        """Index used by the renderer (``ior`` or ``eta``) as a complex number."""
        return complex(self.eta if self.ior is None else self.ior)

    @classmethod
    def from_dict(cls, cfg: dict[str, Any]) -> Material:
        """Build from a config mapping; ``ior`` may be a number or ``[n, k]``.

        Example:
            >>> Material.from_dict({"kind": "metal", "eta": 2.75, "ior": [2.76, 3.84]}).render_ior
            (2.76+3.84j)
        """
        cfg = dict(cfg)
        ior = cfg.get("ior")
        if isinstance(ior, (list, tuple)):
            if len(ior) != 2:
                raise ValueError(f"ior as a list must be [n, k], got {ior}")
            cfg["ior"] = complex(float(ior[0]), float(ior[1]))
        if "albedo" in cfg:
            cfg["albedo"] = tuple(float(a) for a in cfg["albedo"])
        return cls(**cfg)
