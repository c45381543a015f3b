# pppkit-annotate: ground-truth maps (mask, mask_visib, gt_normals_visib, gt_nocs_visib) and
# scene_gt_info.json of every frame, from the meshes in root/models and the poses of scene_gt.json
# (pppkit.data.annotate_dataset: resumable, refuses to overwrite maps it did not write).
#   pppkit-annotate root=/data/mybop layout=bop
#   pppkit-annotate root=/data/ppp use_depth=true depth_tolerance=0.01   # mask out unannotated occluders
root: ???
layout: pppkit          # pppkit: root/<object>/ (scene_gt.json in m) | bop: root/<split>/<scene_id>/ (mm)
scenes: null            # scene folders relative to root (null: every folder with scene_gt.json)
models_root: null       # meshes (mm, obj_{obj_id:06d}.ply) and models_info.json; null: root/models
use_depth: false        # depth/{im_id:06d}.png per frame hides what is in front of the annotated surfaces
depth_tolerance: 0.015  # metres: a pixel stays visible where z_object <= depth + tolerance (BOP: 15 mm)
overwrite: false        # replace map files pppkit-annotate has no record of
progress: true

hydra:
  run:
    dir: outputs/annotate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
