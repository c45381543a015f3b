# pppkit-study: a declared matrix of training runs (objects x variants x seeds, conf/study/*.yaml)
# through Hydra's multirun, each run what pppkit-train composes from the study's overrides; then
# the aggregate (study.md, study.json, study.png, curves.png) in the study folder (docs/study.md).
#   pppkit-study study=tiny                                   # 2 runs x 2 steps: the machinery
#   pppkit-study study=core                                   # CPU: the demo's recipe at its CPU size
#   pppkit-study study=core experiment=paper trainer=gpu      # the paper-size study on a GPU
#   pppkit-study study=core hydra/launcher=joblib hydra.launcher.n_jobs=2
#   pppkit-study study=core aggregate_only=true               # rebuild the aggregate from the finished runs
# Train overrides on the command line (trainer=..., data.num_workers=...) apply to every run.
defaults:
  - train              # every key of pppkit-train: train overrides on the command line are checked here
  - study: tiny        # tiny (the default: 2 runs x 2 steps, the machinery) | core | extended
  - _self_
  - override /experiment: demo   # the recipe of every run: demo (CPU) | paper (GPU, the paper's size)

run: null              # set per job by the sweep: one run name of the matrix (<object>-<variant>-s<seed>)
aggregate_only: false  # true: no training, aggregate the runs that finished (missing ones are marked)

hydra:
  mode: ${pppkit.study_mode:${aggregate_only}}
  sweep:
    dir: studies/${study.name}/${hydra.runtime.choices.experiment}   # the study folder
    subdir: runs/${run}                                               # a run's folder: stable, so a rerun finds it
  sweeper:
    params:
      run: ${pppkit.study_runs:${study}}     # every run of the matrix; run=a,b on the command line picks some
  run:
    dir: ${hydra.sweep.dir}                  # aggregate_only: the study folder
  callbacks:
    study:
      _target_: pppkit.study.hooks.StudyCallback   # before: compose every run, render its data; after: aggregate
