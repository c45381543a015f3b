import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from pppkit.data import ObjectMeta
from pppkit.geometry import symmetry_transforms
from pppkit.sim import (
    DEFAULT_CAMERA,
    OBJECT_NAMES,
    Material,
    SceneConfig,
    corner_normals,
    get_object,
    object_from_mesh,
    render_frame,
)

HALF = DEFAULT_CAMERA.scaled(0.5)  # 306 x 256: the can is about 80 px tall at 0.3 m
NO_CLUTTER = SceneConfig(num_clutter=(0, 0))

# realistic sizes (metres): longest side ranges
SIZES = {
    "cup": (0.09, 0.15),
    "teapot": (0.15, 0.3),
    "can": (0.1, 0.15),
    "fork": (0.15, 0.22),
    "knife": (0.18, 0.25),
    "bottle": (0.18, 0.3),
}
ETAS = {
    "cup": 1.50,
    "teapot": 1.54,
    "can": 1.35,
    "fork": 2.75,
    "knife": 2.75,
    "bottle": 1.52,
}


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_zoo_objects(name):
    obj = get_object(name)
    assert obj.obj_id == OBJECT_NAMES.index(name) + 1
    lo, hi = SIZES[name]
    assert lo <= obj.extents.max() <= hi
    # centred on the tight box: NOCS of every vertex in [0, 1]
    nocs = obj.mesh.vertices / obj.extents + 0.5
    assert nocs.min() >= -1e-6 and nocs.max() <= 1 + 1e-6
    assert obj.eta == ETAS[name]
    assert obj.interfaces == (4 if name == "bottle" else 1)  # the bottle: thin-walled glass, two walls
    assert obj.points.shape == (1000, 3) and obj.points.dtype == np.float32
    assert np.allclose(obj.info["size_x"], obj.extents[0], atol=1e-6)
    assert obj.diameter >= obj.extents.max() - 1e-9
    assert obj.diameter <= np.linalg.norm(obj.extents) + 1e-9


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_only_the_bottle_is_symmetric(name):
    # the paper's models_info: the bottle alone has a symmetry (ADD-S); every other object uses ADD
    obj = get_object(name)
    symmetric = name == "bottle"
    assert obj.symmetric is symmetric
    assert ("symmetries_continuous" in obj.info) is symmetric
    assert "symmetries_discrete" not in obj.info
    meta = ObjectMeta.from_object(obj)  # what the datasets hand to the loss and the metric
    assert meta.symmetric is symmetric
    assert meta.sym_R.shape[0] == (315 if symmetric else 1)


def _turned_render(obj, angle: float):
    """Half-resolution render with the object turned by ``angle`` about its symmetry axis (else z)."""
    axis = np.asarray(obj.info.get("symmetries_continuous", [{"axis": [0, 0, 1]}])[0]["axis"], float)
    R = (Rotation.from_euler("x", -100, degrees=True) * Rotation.from_rotvec(angle * axis)).as_matrix()
    return render_frame(obj, seed=7, camera=HALF, config=NO_CLUTTER, pose=(R, np.array([0.0, 0.0, 0.3])))


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_appearance_matches_symmetry(name):
    # turns of 2 pi / 3 and pi (whole steps of the 72-section revolved meshes): a symmetric object
    # renders the same image, a non-symmetric one (the can's label included) a clearly different one
    obj = get_object(name)
    ref = _turned_render(obj, 0.0)
    for angle in (2 * math.pi / 3, math.pi):
        turned = _turned_render(obj, angle)
        pix = ref.mask_visib | turned.mask_visib
        a, b = ref.quad.mean((0, 1))[pix], turned.quad.mean((0, 1))[pix]
        change = float(np.abs(a - b).mean() / a.mean())
        if obj.symmetric:
            assert change < 0.005, (name, angle, change)
        else:
            assert change > 0.04, (name, angle, change)


def test_symmetries_and_materials():
    R, t = symmetry_transforms(get_object("bottle").info)
    assert R.shape == (315, 3, 3)
    # the continuous symmetry maps the bottle's surface onto itself
    pts = get_object("bottle").points
    moved = pts @ R[100].numpy().T + t[100].numpy()
    from scipy.spatial import cKDTree

    assert np.median(cKDTree(pts).query(moved)[0]) < 0.004
    assert get_object("fork").material.kind == "metal" and get_object("fork").material.render_ior.imag > 0
    assert get_object("bottle").material.kind == "transparent"
    assert get_object("cup").material.texture is not None


def test_points_seeded():
    a = get_object("cup", seed=1, num_points=50).points
    b = get_object("cup", seed=1, num_points=50).points
    c = get_object("cup", seed=2, num_points=50).points
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # sampled points lie on the surface
    _, dist, _ = trimesh.proximity.closest_point(get_object("cup").mesh, a)
    assert dist.max() < 1e-6


def test_corner_normals_sphere_smooth_box_sharp():
    sphere = trimesh.creation.icosphere(3, radius=1.0)
    n = corner_normals(sphere)
    radial = sphere.vertices[sphere.faces]
    radial /= np.linalg.norm(radial, axis=-1, keepdims=True)
    assert np.degrees(np.arccos(np.clip((n * radial).sum(-1), -1, 1))).max() < 1.0
    box = trimesh.creation.box((1, 1, 1))
    nb = corner_normals(box)
    assert np.allclose(nb, box.face_normals[:, None, :].repeat(3, 1))


def test_object_from_mesh_units_and_errors(tmp_path):
    path = tmp_path / "box.obj"
    trimesh.creation.box((2.0, 4.0, 6.0)).export(path)
    obj = object_from_mesh(path, "box", {"kind": "diffuse", "eta": 1.4}, unit="cm")
    assert np.allclose(obj.extents, [0.02, 0.04, 0.06])
    assert math.isclose(obj.diameter, math.sqrt(0.02**2 + 0.04**2 + 0.06**2), rel_tol=1e-6)
    assert obj.interfaces == 1
    glass = object_from_mesh(path, "box", {"kind": "transparent", "eta": 1.5}, unit="cm", interfaces=2)
    assert glass.interfaces == 2
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="interfaces"):
            object_from_mesh(path, "box", {"kind": "transparent", "eta": 1.5}, interfaces=bad)
    with pytest.raises(ValueError, match="unit"):
        object_from_mesh(path, "box", {"kind": "diffuse", "eta": 1.4}, unit="furlong")
    with pytest.raises(FileNotFoundError, match="nope.ply"):
        object_from_mesh(tmp_path / "nope.ply", "x", {"kind": "diffuse", "eta": 1.4})
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat garbage\n")
    with pytest.raises(ValueError, match="bad.ply"):
        object_from_mesh(bad, "x", {"kind": "diffuse", "eta": 1.4})


def test_material_validation():
    with pytest.raises(ValueError, match="kind"):
        Material("glossy", eta=1.5)
    with pytest.raises(ValueError, match="eta"):
        Material("diffuse", eta=0.9)
    with pytest.raises(ValueError, match="complex"):
        Material("diffuse", eta=1.5, ior=complex(1.5, 1.0))
    with pytest.raises(ValueError, match="unknown object"):
        get_object("spoon")
