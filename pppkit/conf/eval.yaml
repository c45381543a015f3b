# pppkit-eval: evaluate a checkpoint on the test split; writes report.md, report.json, BOP results
# CSVs (one per solver) and pictures into the run directory.
#   pppkit-eval ckpt=outputs/train/<run>/checkpoints/best.ckpt
#   pppkit-eval ckpt=... data=layout data.root=/data/ppp_real/cup
# The model (its composed config, rebuilt trusting pppkit and `trust`) and the ROI geometry come
# from the checkpoint; data.roi.* overrides other than the sizes apply on top. The test set is the
# training data the checkpoint records (its data config, root absolute) with any data.* overrides
# on top, unless data=... picks a data config or data_from_run=false (then the composed `data` below). Data of objects the model does not know is
# refused; the first line printed names the dataset, split, ROI count, objects and fingerprint.
defaults:
  - data: simulated
  - pnp: patch
  - model: null        # never set: the model comes from the checkpoint (model=... is refused, saying so)
  - _self_

ckpt: ???              # path to a pppkit checkpoint (best.ckpt / last.ckpt)
trust: []              # modules whose callables a checkpoint's model config may name besides pppkit's, e.g. [mypkg]
data_from_run: true    # evaluate on the training run's data config (see above)
device: cpu            # cpu | cuda | cuda:0 ...
seed: 0
eval:
  split: test
  batch_size: ${data.batch_size}
  max_samples: null
  overlays: 8
  sheet: 4
  bop_dataset: ${data.name}  # BOP files pppnet-{patch,ransac}_<this, letters and digits kept>-<split>.csv

verbose: false          # true: third-party INFO logging too (onnx_ir, onnxscript, Lightning's device lines)

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}          # the overrides of each job: <subdir>/.hydra/overrides.yaml
  job:
    chdir: false
