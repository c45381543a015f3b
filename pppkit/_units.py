"""Length units of the package: the one table of metres per unit (meshes, BOP files, symmetries)."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["BOP_UNITS", "METRES_PER_UNIT", "metres_per_unit"]

METRES_PER_UNIT = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 1e-3, "um": 1e-6, "in": 0.0254, "ft": 0.3048}


#: The units of BOP files (``models_info.json``, ``scene_gt.json``, symmetries).
BOP_UNITS = ("mm", "m")


def metres_per_unit(unit: str, name: str = "unit", allowed: Sequence[str] | None = None) -> float:
    """Metres per ``unit`` (``"m"``, ``"dm"``, ``"cm"``, ``"mm"``, ``"um"``, ``"in"``, ``"ft"``).

    Args:
        unit: the unit.
        name: the argument's name in the error.
        allowed: the units this caller accepts (default: every unit of the table).

    Raises:
        ValueError: a unit outside ``allowed`` (the message names ``name`` and the accepted units).

    Example:
        >>> metres_per_unit("mm")
        0.001
        >>> metres_per_unit("cm", allowed=BOP_UNITS)
        Traceback (most recent call last):
        ...
        ValueError: unit must be one of ('mm', 'm'), got 'cm'
    """
    accepted = tuple(METRES_PER_UNIT) if allowed is None else tuple(allowed)
    if unit not in accepted:
        raise ValueError(f"{name} must be one of {accepted}, got {unit!r}")
    return METRES_PER_UNIT[unit]
