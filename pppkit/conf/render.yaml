# pppkit-render: render a simulated dataset in the PPP-Net layout (resumable).
#   pppkit-render                                        # default: data=simulated, cup, 1000 frames
#   pppkit-render data.objects=[cup,can] data.render.num_frames=300 data.render.workers=4
#   pppkit-render data.name=mysim 'data.camera={scale:0.5}'   # half resolution (camera is null by default)
defaults:
  - data: simulated
  - _self_

verbose: false          # true: third-party INFO logging too (onnx_ir, onnxscript, Lightning's device lines)

hydra:
  run:
    dir: outputs/render/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
