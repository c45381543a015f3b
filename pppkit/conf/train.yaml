# pppkit-train: train PPP-Net with Lightning.
#   pppkit-train                                   # paper setup on the default simulated data (CPU trainer)
#   pppkit-train experiment=demo                   # the short CPU demo run
#   pppkit-train model=rgb model/size=cpu trainer=gpu data.objects=[teapot]
#   pppkit-train -m model=pppnet,rgb,polar_rgb,polar_rgb_normals,concat data.objects=[cup],[can]
#   pppkit-train resume=outputs/train/<run>/checkpoints/last.ckpt      # exact resume
# User config dirs: add `hydra.searchpath=[file:///abs/path/to/my_conf]` (groups there extend ours).
defaults:
  - model: pppnet
  - data: simulated
  - pnp: patch
  - trainer: cpu
  - optim: adam        # adam (paper: lr 1e-4) | adamw; or any torch optimizer via optim._target_
  - scheduler: step    # step (paper: halved every 50 epochs) | cosine | flat_cosine
  - logger: csv        # csv | tensorboard | mlflow | wandb | none (each a _target_ config)
  - callbacks: none    # none | lr_monitor | early_stopping | default, or a list [lr_monitor,early_stopping]
  - _self_
  - experiment: null

seed: 0
loss:                  # kwargs of pppkit.losses.PoseLoss / GeometryLoss (term weights; the paper's are all 1)
  pose: {w_rot: 1.0, w_center: 1.0, w_z: 1.0, closest: loss, depth: absolute}   # depth: absolute | relative (L_z)
  geometry: {w_mask: 1.0, w_nocs: 1.0, w_normals: 1.0, mask_kind: l1}
  translation_fit: {weight: 0.0, mask_threshold: 0.5, steps: 2}   # TranslationFitLoss: the NOCS's translation under the true rotation; 0 = off
teacher:               # Patch-PnP sees ground-truth NOCS/normals for a share 1 - step/steps of the samples
  steps: 0             # during the first `steps` optimisation steps; 0 = off (the paper)
lr_factors: {}         # lr factor per child module of the model, e.g. {pnp: 0.25}: PPP-Net's Patch-PnP at a quarter of optim.lr
compile: false         # torch.compile the network and its losses for training (compile_for_training; docs/experiments.md)
checkpoint:
  monitor: val/${pnp.primary}/add_s@0.1d   # mean ADD(-S) recall at 0.1 d of the primary solver
  mode: max
  save_top_k: 1
  save_last: true
resume: null           # checkpoint path to resume from exactly (step, optimizer, scheduler, loops)
finite_check: true     # a non-finite loss or gradient stops training (FloatingPointError naming the step and frames)
eval_after_fit: true   # evaluate the best checkpoint on the test split and write the report
eval:
  split: test
  batch_size: ${data.batch_size}
  max_samples: null    # cap on test ROIs (null = all)
  overlays: 8          # pictures: 3D box overlays for this many test ROIs
  sheet: 4             # pictures: input / priors / normals / NOCS sheet for this many ROIs
  bop_dataset: ${data.name}  # BOP files pppnet-{patch,ransac}_<this, letters and digits kept>-<split>.csv

verbose: false          # true: third-party INFO logging too (onnx_ir, onnxscript, Lightning's device lines)

hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}          # the overrides of each job: <subdir>/.hydra/overrides.yaml
  job:
    chdir: false
  callbacks:
    sweep_table:                      # a multirun writes <sweep dir>/summary.md: one row per job
      _target_: pppkit.apps.sweep.SweepTable
