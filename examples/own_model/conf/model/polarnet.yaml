# The example's own model, selectable as model=polarnet once this folder is on Hydra's search path:
#   pppkit-train hydra.searchpath=[file://$PWD/examples/own_model/conf] model=polarnet
# (with examples/own_model on PYTHONPATH, so that `polarnet` imports).
defaults:
  - size: tiny      # pppkit's model/size group: in_size and out_size below follow it
  - _self_

_target_: polarnet.PolarNet
in_size: ${model_size.in_size}
out_size: ${model_size.out_size}
width: 16
decoder_width: 32
