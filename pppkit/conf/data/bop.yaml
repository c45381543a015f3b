# A BOP-layout dataset with polarised images (pppkit.data.BopPolarDataset): root/<split>/<scene_id>/
# pol/{im_id:06d}_{0,45,90,135}.png, mask_visib/, gt_normals_visib/, gt_nocs_visib/ per instance
# ({im_id:06d}_{gt_id:06d}.png, made by pppkit-annotate), scene_gt.json (mm), scene_camera.json,
# scene_gt_info.json; root/models/ (mm, models_info.json) and root/test_targets_bop19.json.
# Several objects per frame. See docs/own-camera.md.
#   pppkit-train data=bop data.root=/data/mybop
defaults:
  - layout
  - _self_
name: bop
layout: bop
bop:
  train_split: train           # the folder of the training scenes (e.g. train_real, train_pbr)
  test_split: test             # the folder of the test scenes
  targets_file: test_targets_bop19.json   # under root: the test instances (null: every instance of test_split)
objects: null                  # object names (models_info "name") or ids to keep (null = all)
