# @package _global_
# The paper's training setup (Gao et al. 2022, Sec. 4): full PPP-Net at paper size (ResNet-34,
# ROI 256 -> 64), Adam lr 1e-4 halved every 50 epochs, 200 epochs, ~10 % of the frames for
# training and 90 % for testing, one model per object. Meant for a GPU:
#   pppkit-train experiment=paper data.objects=[teapot]
#   pppkit-train -m experiment=paper data.objects=[cup],[teapot],[can],[fork],[knife],[bottle]
defaults:
  - override /model: pppnet
  - override /trainer: gpu
  - override /optim: adam
  - override /scheduler: step

trainer:
  max_epochs: 200
  check_val_every_n_epoch: 10
