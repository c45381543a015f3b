# What core and extended share (not a study of its own): the data and the recipe per experiment.
# One dataset per recipe, the same for every study, variant and seed (each object its own folder in
# it): about 10 % of the frames train, a validation split drawn from them chooses the checkpoint,
# the rest is the test split, evaluated once per run.
name: simulator
objects: []
variants: {}
seeds: [0]
overrides: []          # extra overrides of every run (after the recipe, before the run's own)
recipes:
  demo:                # CPU: the demo's recipe (conf/experiment/demo.yaml: AdamW, cosine, teacher, lr factors) at its size
    - model/size=small
    - data.name=study_cpu
    - data.render.num_frames=1500      # per object: ~150 train (30 of them validation), ~1350 test
    - data.render.train_fraction=0.1
    - data.val_fraction=0.2
    - data.batch_size=16
    - trainer.max_steps=1500           # the CPU budget: equal for every run
    - trainer.val_check_interval=150
  paper:               # GPU: experiment=paper (ResNet-34, ROI 256 -> 64, Adam 1e-4, 200 epochs) on the full camera
    - data.name=study_paper
    - data.render.num_frames=1500
    - data.render.train_fraction=0.1
    - data.val_fraction=0.2
    - data.batch_size=16
