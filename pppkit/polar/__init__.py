"""pppkit.polar: differentiable polarisation physics (Stokes, Fresnel DOLP, physical normal priors,
forward model, sensor mosaics). Conventions: docs/polarisation.md."""

from .forward import polarisation_stokes, render_polarisation
from .fresnel import (
    brewster_angle,
    dolp_diffuse,
    dolp_diffuse_max,
    dolp_specular,
    dolp_specular_complex,
    dolp_transmitted,
    zenith_from_dolp_diffuse,
    zenith_from_dolp_specular,
    zenith_from_dolp_transmitted,
)
from .mosaic import ALIGNS, PATTERNS, demosaic, mosaic, sensor_counts
from .normals import (
    physical_normals,
    rotate_from_optical_axis,
    rotate_to_optical_axis,
    view_directions,
)
from .priors import COMPILE_MIN_PIXELS, PROJECTIONS, REC709_WEIGHTS, PolarPriors, PolarPriorsResult
from .refractive import RefractiveIndexFit, estimate_refractive_index
from .stokes import (
    DEFAULT_ANGLES,
    aolp,
    dolp,
    intensities_from_stokes,
    mirror_angles,
    saturated_pixels,
    stokes_from_intensities,
    unpolarised_intensity,
)
from .synthetic import sphere_normals

__all__ = [
    "ALIGNS",
    "COMPILE_MIN_PIXELS",
    "DEFAULT_ANGLES",
    "PATTERNS",
    "REC709_WEIGHTS",
    "PROJECTIONS",
    "PolarPriors",
    "PolarPriorsResult",
    "RefractiveIndexFit",
    "aolp",
    "brewster_angle",
    "demosaic",
    "dolp",
    "dolp_diffuse",
    "dolp_diffuse_max",
    "dolp_specular",
    "dolp_specular_complex",
    "dolp_transmitted",
    "estimate_refractive_index",
    "intensities_from_stokes",
    "mirror_angles",
    "mosaic",
    "physical_normals",
    "polarisation_stokes",
    "render_polarisation",
    "rotate_from_optical_axis",
    "rotate_to_optical_axis",
    "saturated_pixels",
    "sensor_counts",
    "sphere_normals",
    "stokes_from_intensities",
    "unpolarised_intensity",
    "view_directions",
    "zenith_from_dolp_diffuse",
    "zenith_from_dolp_specular",
    "zenith_from_dolp_transmitted",
]
