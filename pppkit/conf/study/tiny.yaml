# The machinery's test: one object, 2 variants, 1 seed, 2 steps at the tiny size on a tiny render.
#   pppkit-study study=tiny
name: tiny
objects: [can]
variants:
  rgb: [model=rgb]
  full: []
seeds: [0]
overrides: []
recipes:
  demo:
    - model/size=tiny
    - model_size.encoder_width=16
    - data.name=study_tiny
    - data.camera={scale:0.2}
    - data.render.num_frames=8
    - data.render.train_fraction=0.5
    - data.render.workers=0
    - data.val_fraction=0.5
    - data.batch_size=2
    - data.num_points=200
    - trainer.max_steps=2
    - trainer.val_check_interval=2
    - trainer.log_every_n_steps=1
    - trainer.enable_progress_bar=false
    - eval.overlays=0
    - eval.sheet=0
