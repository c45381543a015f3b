# Thin metal at CPU scale: does the input's resolution limit the fork and the knife? Full PPP-Net on the recipe
# of `thin` (thin_common.yaml: the half-resolution camera, 306 x 256, and ROI 64 -> 32; `full`:
# thin's run) against the paper's camera, 612 x 512, with ROI 128 -> 32 (`camera_full`: its own
# dataset, study_cpu_full, with the same frame counts, split and render seed), at the same 1,500
# steps. A probe: one seed.
#   pppkit-study study=thin_camera
defaults:
  - thin_common
  - _self_
name: thin_camera
objects: [fork, knife]
variants:
  full: []                                                                  # thin's run: 306 x 256, ROI 64
  camera_full: [data.name=study_cpu_full, data.camera=null, model_size.in_size=128]   # 612 x 512, ROI 128
seeds: [0]
reference: full
