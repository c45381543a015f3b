"""pppkit.data: datasets of polarimetric frames — the on-disk layout, ROI samples, datasets and the DataModule.

The simulator lives in :mod:`pppkit.sim`; its public names (``Camera``, ``get_object``,
``render_frame``, ...) are re-exported here so older imports keep working.

``PolarDataModule`` (a Lightning ``LightningDataModule``) is imported lazily, so the rest of the
package does not import Lightning.
"""

from __future__ import annotations

from typing import Any

# the simulator's names, re-exported: pppkit.sim is their home
from pppkit.sim import (
    DEFAULT_CAMERA,
    OBJECT_MATERIALS,
    OBJECT_NAMES,
    Body,
    Camera,
    Environment,
    Frame,
    Material,
    MeshIntersector,
    ObjectModel,
    ProceduralTexture,
    RayHits,
    Scene,
    SceneConfig,
    cast_rays,
    corner_normals,
    fresnel_reflectance,
    get_object,
    object_from_mesh,
    pixel_rays,
    render_frame,
    render_scene,
    resolve_objects,
    sample_environment,
    sample_scene,
    sample_texture,
)

from .annotate import (
    AnnotationModel,
    InstanceMaps,
    annotate_dataset,
    annotate_frame,
    compare_maps,
    load_annotation_models,
)
from .augment import AUGMENT_KEYS, PhotometricAugment, add_sensor_noise
from .bop import BOP_TARGETS, bop_split, load_bop_scene, load_bop_targets, write_bop_dataset
from .bop_dataset import BopPolarDataset
from .datasets import PolarPoseDataset, SimulatedPolarDataset
from .fingerprint import (
    FLOAT_RTOL,
    DatasetMismatchError,
    fingerprint_diff,
    fingerprint_hash,
    load_fingerprint,
    render_fingerprint,
    select_objects,
)
from .layout import decode_nocs, decode_normals, encode_nocs, encode_normals, read_image
from .prefetch import PrefetchLoader
from .samples import SAMPLE_KEYS, ObjectMeta, make_sample
from .sampling import EpochSampler, seed_from
from .splits import EXTRA_TRAIN_START, extra_train_ids, load_split, make_split, with_extra_train, with_validation
from .writer import write_dataset, write_frame

__all__ = [
    "AUGMENT_KEYS",
    "AnnotationModel",
    "BOP_TARGETS",
    "DEFAULT_CAMERA",
    "EXTRA_TRAIN_START",
    "OBJECT_MATERIALS",
    "OBJECT_NAMES",
    "SAMPLE_KEYS",
    "Body",
    "BopPolarDataset",
    "Camera",
    "DatasetMismatchError",
    "EpochSampler",
    "InstanceMaps",
    "Environment",
    "Frame",
    "Material",
    "MeshIntersector",
    "ObjectMeta",
    "ObjectModel",
    "PhotometricAugment",
    "PolarDataModule",
    "PrefetchLoader",
    "PolarPoseDataset",
    "ProceduralTexture",
    "RayHits",
    "Scene",
    "SceneConfig",
    "SimulatedPolarDataset",
    "add_sensor_noise",
    "annotate_dataset",
    "annotate_frame",
    "bop_split",
    "cast_rays",
    "compare_maps",
    "corner_normals",
    "decode_nocs",
    "decode_normals",
    "encode_nocs",
    "encode_normals",
    "extra_train_ids",
    "fingerprint_diff",
    "FLOAT_RTOL",
    "fingerprint_hash",
    "fresnel_reflectance",
    "get_object",
    "load_annotation_models",
    "load_bop_scene",
    "load_bop_targets",
    "load_fingerprint",
    "load_split",
    "make_sample",
    "make_split",
    "object_from_mesh",
    "pixel_rays",
    "read_image",
    "render_fingerprint",
    "render_frame",
    "render_scene",
    "resolve_objects",
    "sample_environment",
    "sample_scene",
    "sample_texture",
    "seed_from",
    "select_objects",
    "with_extra_train",
    "with_validation",
    "write_bop_dataset",
    "write_dataset",
    "write_frame",
]


def __getattr__(name: str) -> Any:
    if name == "PolarDataModule":
        from .datamodule import PolarDataModule

        return PolarDataModule
    raise AttributeError(f"module 'pppkit.data' has no attribute {name!r}")
