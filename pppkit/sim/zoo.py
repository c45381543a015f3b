"""Object zoo: six procedural objects mirroring the paper's, user meshes in any unit, and object specs resolved.

Meshes are built with trimesh from revolution profiles, tori and extrusions (nothing downloaded),
at realistic sizes in metres, centred on their tight bounding box (so NOCS ``x / extent + 0.5`` is
in [0, 1]). Each object carries a :class:`~pppkit.sim.materials.Material`, a BOP-style
``models_info`` entry (metres, ``unit: "m"``), and seeded surface points.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.distance import pdist

from pppkit._errors import MissingFileError
from pppkit._units import metres_per_unit

from .materials import Material
from .mesh import arc_tube, bend, corner_normals, densify, extrude_convex, revolve, sample_surface
from .raycast import MeshIntersector

__all__ = [
    "OBJECT_MATERIALS",
    "OBJECT_NAMES",
    "PRIOR_INTERFACES",
    "ObjectModel",
    "get_object",
    "object_from_mesh",
    "resolve_objects",
]

OBJECT_NAMES = ("cup", "teapot", "can", "fork", "knife", "bottle")

# Paper refractive indices for the priors; render indices for conductors are complex (550 nm):
# stainless steel ~ 2.76 + 3.84i, aluminium ~ 0.96 + 6.69i.
# Fork and knife share one material (frozen): stainless steel n + ik, the priors' paper η 2.75.
_STAINLESS_STEEL = Material("metal", eta=2.75, ior=complex(2.76, 3.84), albedo=(0.95, 0.95, 0.95), roughness=0.02)

OBJECT_MATERIALS: dict[str, Material] = {
    "cup": Material(
        "diffuse",
        eta=1.50,
        albedo=(0.75, 0.2, 0.15),
        texture="stripes",
        specular=1.0,
        roughness=0.06,
    ),
    "teapot": Material(
        "diffuse",
        eta=1.54,
        albedo=(0.85, 0.85, 0.8),
        texture=None,
        specular=1.0,
        roughness=0.03,
    ),
    "can": Material(
        "metal",
        eta=1.35,
        ior=complex(0.96, 6.69),
        albedo=(0.9, 0.9, 0.92),
        texture="label",
        roughness=0.05,
    ),
    "fork": _STAINLESS_STEEL,
    "knife": _STAINLESS_STEEL,
    "bottle": Material("transparent", eta=1.52, albedo=(0.93, 0.97, 0.94), roughness=0.0),
}

# Surfaces the light seen through a transparent object crosses, for the priors' diffuse model
# (dolp_transmitted): the bottle is thin-walled glass, entered and left through two walls. The
# count is a fact of the shape (a solid glass body has 2), not of the material; 1 elsewhere.
PRIOR_INTERFACES: dict[str, int] = {"bottle": 4}

_SYM_AXIS_Z = [{"axis": [0.0, 0.0, 1.0], "offset": [0.0, 0.0, 0.0]}]


@dataclass(eq=False)
class ObjectModel:
    """A rigid object: mesh in metres (model frame), material and BOP-style metadata.

    Attributes:
        name: object name.
        obj_id: BOP object id (``OBJECT_NAMES`` index + 1 for the zoo).
        mesh: trimesh mesh in metres, centred on its tight bounding box.
        material: renderer material.
        eta: refractive index for the priors (``material.eta``).
        interfaces: surfaces the light seen through the object crosses, for the priors' diffuse
            branch (1 = opaque: the single-interface diffuse model; 4 = a thin-walled glass vessel).
        info: ``models_info`` entry in metres (``unit: "m"``; BOP keys + symmetries).
        extents: ``(3,)`` tight box size in metres.
        diameter: largest distance between two vertices, metres.
        symmetric: whether the object has (discrete or continuous) symmetries.
        points: ``(P, 3)`` surface points sampled with a fixed seed, metres.
    """

    name: str
    obj_id: int
    mesh: trimesh.Trimesh
    material: Material
    eta: float
    info: dict[str, Any]
    extents: np.ndarray
    diameter: float
    symmetric: bool
    points: np.ndarray
    interfaces: int = 1
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        # the Embree scene is not picklable: rebuild it lazily in worker processes
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state

    @property
    def corner_normals(self) -> np.ndarray:
        """``(F, 3, 3)`` crease-aware per-corner normals (smooth within 30 degrees)."""
        if "corner_normals" not in self._cache:
            self._cache["corner_normals"] = corner_normals(self.mesh)
        return self._cache["corner_normals"]

    @property
    def radius(self) -> float:
        """Largest vertex distance from the model origin (bounding sphere), metres (cached)."""
        if "radius" not in self._cache:
            self._cache["radius"] = float(np.linalg.norm(self.mesh.vertices, axis=1).max())
        return self._cache["radius"]

    @property
    def intersector(self) -> Any:
        """Cached :class:`~pppkit.sim.raycast.MeshIntersector` of ``mesh`` (model frame)."""
        if "intersector" not in self._cache:
            self._cache["intersector"] = MeshIntersector(self.mesh, self.corner_normals)
        return self._cache["intersector"]


def _cup() -> trimesh.Trimesh:
    h, rb, rt, wall = 0.095, 0.034, 0.042, 0.003
    profile = densify(
        [
            (0.0, 0.0),
            (rb, 0.0),
            (rt, h),
            (rt - wall, h),
            (rb - wall, wall),
            (0.0, wall),
        ],
        0.006,
    )
    body = revolve(profile)
    handle = arc_tube(0.03, 0.006, -math.pi / 2 + 0.3, math.pi / 2 - 0.3)
    handle.apply_translation([rt + 0.006, 0.0, h * 0.52])
    return trimesh.util.concatenate([body, handle])


def _teapot() -> trimesh.Trimesh:
    prof = [(0.0, 0.0), (0.045, 0.0), (0.048, 0.004)]
    prof += [(0.068 * math.sin(a) + 0.004, 0.055 - 0.05 * math.cos(a)) for a in np.linspace(0.35, math.pi - 0.55, 14)]
    prof += [
        (0.035, 0.102),
        (0.036, 0.106),
        (0.012, 0.112),
        (0.008, 0.122),
        (0.0, 0.124),
    ]
    body = revolve(densify(prof, 0.006))
    spout = trimesh.creation.cone(radius=0.014, height=0.09, sections=32)
    spout.apply_transform(trimesh.transformations.rotation_matrix(math.radians(55), [0, 1, 0]))
    spout.apply_translation([0.045, 0.0, 0.035])
    handle = arc_tube(0.035, 0.007, -math.pi / 2 - 0.1, math.pi / 2 + 0.1)
    handle.apply_transform(trimesh.transformations.rotation_matrix(math.pi, [0, 0, 1]))
    handle.apply_translation([-0.06, 0.0, 0.058])
    return trimesh.util.concatenate([body, spout, handle])


def _can() -> trimesh.Trimesh:
    r, h = 0.033, 0.122
    prof = [
        (0.0, 0.004),
        (0.025, 0.0),
        (0.031, 0.002),
        (r, 0.01),
        (r, h - 0.012),
        (0.028, h - 0.002),
        (0.027, h),
        (0.025, h),
        (0.024, h - 0.004),
        (0.0, h - 0.004),
    ]
    return revolve(densify(prof, 0.006))


def _fork() -> trimesh.Trimesh:
    # handle (x in [-0.10, 0.02]) tapering to the neck, then a head with four tines along +x
    handle = extrude_convex(
        np.array(
            [
                [-0.1, -0.005],
                [0.0, -0.0035],
                [0.02, -0.003],
                [0.02, 0.003],
                [0.0, 0.0035],
                [-0.1, 0.005],
                [-0.104, 0.0],
            ]
        ),
        0.0028,
    )
    head = extrude_convex(
        np.array(
            [
                [0.018, -0.003],
                [0.04, -0.0115],
                [0.045, -0.0115],
                [0.045, 0.0115],
                [0.04, 0.0115],
                [0.018, 0.003],
            ]
        ),
        0.0022,
    )
    tines = []
    for y in (-0.0095, -0.0032, 0.0032, 0.0095):
        tine = extrude_convex(
            np.array(
                [
                    [0.044, y - 0.0018],
                    [0.083, y - 0.0012],
                    [0.086, y],
                    [0.083, y + 0.0012],
                    [0.044, y + 0.0018],
                ]
            ),
            0.0020,
        )
        tines.append(tine)
    return bend(trimesh.util.concatenate([handle, head, *tines]), 0.01, 0.9)


def _knife() -> trimesh.Trimesh:
    handle = extrude_convex(
        np.array(
            [
                [-0.11, -0.008],
                [0.0, -0.0075],
                [0.004, -0.006],
                [0.004, 0.0065],
                [0.0, 0.0085],
                [-0.11, 0.0085],
                [-0.114, 0.0],
            ]
        ),
        0.008,
    )
    # blade: straight spine at +y, curved cutting edge toward the tip
    edge = [(0.004 + 0.1 * s, -0.006 - 0.004 * math.sin(math.pi * s) + 0.014 * s**3) for s in np.linspace(0, 1, 12)]
    outline = np.array(edge + [(0.104, 0.008), (0.004, 0.008)])
    blade = extrude_convex(outline, 0.0016)
    return trimesh.util.concatenate([handle, blade])


def _bottle() -> trimesh.Trimesh:
    r, h, wall, neck = 0.035, 0.22, 0.0025, 0.013
    outer = [(0.0, 0.0), (r - 0.004, 0.0), (r, 0.005), (r, 0.13)]
    outer += [
        (neck + (r - neck) * (0.5 + 0.5 * math.cos(a)), 0.13 + 0.05 * a / math.pi) for a in np.linspace(0.2, math.pi, 8)
    ]
    outer += [
        (neck, h - 0.01),
        (neck + 0.002, h - 0.006),
        (neck + 0.002, h),
        (neck - wall, h),
    ]
    inner = [(neck - wall, 0.18 + wall)]
    inner += [
        (
            neck - wall + (r - neck) * (0.5 - 0.5 * math.cos(a)),
            0.18 - 0.05 * a / math.pi,
        )
        for a in np.linspace(0.0, math.pi - 0.2, 8)
    ]
    inner += [
        (r - wall, 0.13),
        (r - wall, wall + 0.005),
        (r - 0.004 - wall, wall),
        (0.0, wall),
    ]
    return revolve(densify(outer + inner, 0.006))


_BUILDERS = {
    "cup": _cup,
    "teapot": _teapot,
    "can": _can,
    "fork": _fork,
    "knife": _knife,
    "bottle": _bottle,
}
# As the paper's models_info: only the bottle is symmetric. The other revolved shape, the can,
# carries a label with no rotational symmetry (``ProceduralTexture`` kind ``"label"``), the cup's
# stripes and handle and the teapot's spout and handle break their axes: ADD, not ADD-S.
_SYMMETRIES = {"bottle": _SYM_AXIS_Z}


def _models_info(
    mesh: trimesh.Trimesh,
    symmetries_continuous: list | None,
    symmetries_discrete: list | None,
) -> dict:
    lo, hi = mesh.bounds
    size = hi - lo
    hull = mesh.convex_hull.vertices if len(mesh.vertices) > 3 else mesh.vertices
    info: dict[str, Any] = {
        "unit": "m",
        "diameter": float(pdist(hull).max()),
        "min_x": float(lo[0]),
        "min_y": float(lo[1]),
        "min_z": float(lo[2]),
        "size_x": float(size[0]),
        "size_y": float(size[1]),
        "size_z": float(size[2]),
    }
    if symmetries_continuous:
        info["symmetries_continuous"] = [dict(s) for s in symmetries_continuous]
    if symmetries_discrete:
        info["symmetries_discrete"] = [list(map(float, s)) for s in symmetries_discrete]
    return info


def _make_model(
    name: str,
    obj_id: int,
    mesh: trimesh.Trimesh,
    material: Material,
    num_points: int,
    seed: int,
    symmetries_continuous: list | None = None,
    symmetries_discrete: list | None = None,
    interfaces: int = 1,
) -> ObjectModel:
    if isinstance(interfaces, bool) or not isinstance(interfaces, int) or interfaces < 1:
        raise ValueError(f"interfaces must be an int >= 1 (1 = opaque, 4 = thin-walled glass), got {interfaces!r}")
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    info = _models_info(mesh, symmetries_continuous, symmetries_discrete)
    return ObjectModel(
        name=name,
        obj_id=obj_id,
        mesh=mesh,
        material=material,
        eta=float(material.eta),
        info=info,
        extents=(mesh.bounds[1] - mesh.bounds[0]).astype(np.float32),
        diameter=info["diameter"],
        symmetric=bool(symmetries_continuous or symmetries_discrete),
        points=sample_surface(mesh, num_points, seed),
        interfaces=interfaces,
    )


_ZOO_CACHE: dict[tuple[str, int, int], ObjectModel] = {}


def get_object(
    name: str,
    *,
    num_points: int = 1000,
    seed: int = 0,
    material: Material | None = None,
) -> ObjectModel:
    """Return a zoo object by name (``cup``, ``teapot``, ``can``, ``fork``, ``knife``, ``bottle``).

    Args:
        name: one of :data:`OBJECT_NAMES`; ``obj_id`` is its index + 1.
        num_points: number of seeded model points ``P``.
        seed: seed of the point sampling.
        material: override of the default material (:data:`OBJECT_MATERIALS`).

    Returns:
        The :class:`ObjectModel` (built once per process and cached).

    Example:
        >>> can = get_object("can")
        >>> can.obj_id, can.symmetric, can.points.shape
        (3, False, (1000, 3))
        >>> get_object("bottle").info["symmetries_continuous"][0]["axis"]
        [0.0, 0.0, 1.0]
        >>> bool(abs(can.extents[2] - 0.122) < 1e-6)
        True
    """
    if name not in _BUILDERS:
        raise ValueError(f"unknown object {name!r}; the zoo has {OBJECT_NAMES} (use object_from_mesh for your own)")
    key = (name, num_points, seed)
    if key not in _ZOO_CACHE:
        _ZOO_CACHE[key] = _make_model(
            name,
            OBJECT_NAMES.index(name) + 1,
            _BUILDERS[name](),
            OBJECT_MATERIALS[name],
            num_points,
            seed,
            symmetries_continuous=_SYMMETRIES.get(name),
            interfaces=PRIOR_INTERFACES.get(name, 1),
        )
    model = _ZOO_CACHE[key]
    if material is not None:
        model = ObjectModel(
            **{
                **model.__dict__,
                "material": material,
                "eta": float(material.eta),
                "_cache": {},
            }
        )
    return model


def object_from_mesh(
    path: str | Path,
    name: str,
    material: Material | dict,
    unit: str = "mm",
    *,
    obj_id: int | None = None,
    symmetries_continuous: list | None = None,
    symmetries_discrete: list | None = None,
    num_points: int = 1000,
    seed: int = 0,
    interfaces: int = 1,
) -> ObjectModel:
    """Load a user mesh (``.ply``, ``.obj``, ``.stl``, ...) as an :class:`ObjectModel`.

    The mesh is converted to metres and re-centred on its bounding box (NOCS convention); give
    symmetries in the BOP form of the model frame *after* re-centring, translations in metres.

    Args:
        path: mesh file readable by trimesh.
        name: object name.
        material: a :class:`Material` or a config mapping for :meth:`Material.from_dict`.
        unit: length unit of the file: ``"m"``, ``"dm"``, ``"cm"``, ``"mm"``, ``"um"``, ``"in"``, ``"ft"``.
        obj_id: BOP id (default: 1 + number of zoo objects).
        symmetries_continuous / symmetries_discrete: BOP symmetry entries (metres).
        num_points / seed: seeded model points.
        interfaces: surfaces the light seen through the object crosses, for the priors (1 =
            opaque; 2 = solid glass; 4 = a thin-walled glass vessel).

    Returns:
        The :class:`ObjectModel`.

    Example:
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "box.stl")
        >>> _ = trimesh.creation.box((20.0, 40.0, 60.0)).export(path)
        >>> obj = object_from_mesh(path, "box", {"kind": "diffuse", "eta": 1.5}, unit="mm")
        >>> [round(float(e), 3) for e in obj.extents]
        [0.02, 0.04, 0.06]
    """
    path = Path(path)
    scale = metres_per_unit(unit)
    if not path.is_file():
        raise MissingFileError(f"{path}: mesh file not found")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many types on bad files
        raise ValueError(f"{path}: cannot read mesh ({err})") from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path}: no triangles found")
    mesh.apply_scale(scale)
    if isinstance(material, dict):
        material = Material.from_dict(material)
    return _make_model(
        name,
        obj_id if obj_id is not None else len(OBJECT_NAMES) + 1,
        mesh,
        material,
        num_points,
        seed,
        symmetries_continuous,
        symmetries_discrete,
        interfaces,
    )


def resolve_objects(
    objects: Sequence[str | ObjectModel | Mapping[str, Any]] | str | None,
    num_points: int = 1000,
) -> list[ObjectModel]:
    """Objects from zoo names, :class:`ObjectModel` instances or config mappings.

    A mapping is ``{"name", "path", "unit", "material": {...}, optional "obj_id", "symmetries_*"}``
    for :func:`object_from_mesh`.

    Example:
        >>> [o.obj_id for o in resolve_objects(["fork", "cup"])]
        [4, 1]
    """
    if objects is None:
        objects = OBJECT_NAMES
    if isinstance(objects, str):
        objects = [objects]
    out = []
    for spec in objects:
        if isinstance(spec, ObjectModel):
            out.append(spec)
        elif isinstance(spec, str):
            out.append(get_object(spec, num_points=num_points))
        elif isinstance(spec, Mapping):
            spec = dict(spec)
            if "path" not in spec or "name" not in spec or "material" not in spec:
                raise ValueError(f"object config needs 'name', 'path' and 'material', got keys {sorted(spec)}")
            out.append(
                object_from_mesh(
                    spec.pop("path"),
                    spec.pop("name"),
                    spec.pop("material"),
                    num_points=num_points,
                    **spec,
                )
            )
        else:
            raise TypeError(f"objects entries must be names, ObjectModel or mappings, got {type(spec).__name__}")
    names = [o.name for o in out]
    ids = [o.obj_id for o in out]
    if len(set(names)) != len(names) or len(set(ids)) != len(ids):
        raise ValueError(f"object names and ids must be unique, got names {names} and ids {ids}")
    return out
