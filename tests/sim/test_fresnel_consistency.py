"""The simulator's numpy Fresnel (s/p reflectances) agrees with pppkit.polar.fresnel's DOLPs."""

from __future__ import annotations

import numpy as np
import torch

from pppkit.polar import dolp_diffuse, dolp_specular, dolp_specular_complex
from pppkit.sim import fresnel_rs_rp

ZENITH = np.linspace(0.01, 1.55, 200)


def _dolp_reflected(rs: np.ndarray, rp: np.ndarray) -> np.ndarray:
    return (rs - rp) / (rs + rp)


def test_specular_dolp_matches_polar_fresnel():
    for eta in (1.35, 1.5, 2.75):
        rs, rp = fresnel_rs_rp(np.cos(ZENITH), eta)
        ref = dolp_specular(torch.from_numpy(ZENITH), eta).numpy()
        np.testing.assert_allclose(_dolp_reflected(rs, rp), ref, atol=1e-9)


def test_complex_index_dolp_matches_polar_fresnel():
    for n, k in ((2.76, 3.84), (0.96, 6.69)):
        rs, rp = fresnel_rs_rp(np.cos(ZENITH), complex(n, k))
        ref = dolp_specular_complex(torch.from_numpy(ZENITH), n, k).numpy()
        np.testing.assert_allclose(_dolp_reflected(rs, rp), ref, atol=1e-9)


def test_transmitted_dolp_matches_diffuse_dolp():
    # light leaving the surface at zenith theta came from inside at asin(sin(theta) / eta):
    # its DOLP (T_p - T_s) / (T_p + T_s) is the diffuse DOLP of polar.fresnel
    for eta in (1.35, 1.5, 2.75):
        inner = np.arcsin(np.sin(ZENITH) / eta)
        rs, rp = fresnel_rs_rp(np.cos(inner), 1.0 / eta)
        ts, tp = 1.0 - rs, 1.0 - rp
        ref = dolp_diffuse(torch.from_numpy(ZENITH), eta).numpy()
        np.testing.assert_allclose((tp - ts) / (tp + ts), ref, atol=1e-9)


def test_unpolarised_reflectance_matches_polar_fresnel():
    # the mixed refractive-index model of pppkit.polar attenuates the diffuse part by 1 - R
    from pppkit.polar.fresnel import _reflectance_sc
    from pppkit.sim import fresnel_reflectance

    z = torch.from_numpy(ZENITH)
    for eta in (1.35, 1.5, 2.75):
        ref = _reflectance_sc(torch.sin(z) ** 2, torch.cos(z), eta).numpy()
        np.testing.assert_allclose(fresnel_reflectance(np.cos(ZENITH), eta), ref, atol=1e-12)
