# A pose model of your own (a pppkit.models.PoseModel subclass), named on the command line:
#   pppkit-train model=custom model._target_=mypkg.MyNet +model.hidden=32
#   pppkit-eval ckpt=outputs/train/<run>/checkpoints/best.ckpt trust=[mypkg]
# It is built with in_size and out_size from the model size (model/size=..., or model_size.*
# overrides); add its own arguments with +model.<name>=<value>, or write a yaml of your own
# (model=<file> from a config folder on hydra.searchpath). See docs/models.md, "Bring your own model".
defaults:
  - size: paper
  - _self_

_target_: ???
in_size: ${model_size.in_size}
out_size: ${model_size.out_size}
