# pppkit-export: write a checkpoint's whole pipeline (priors, network, Patch-PnP, pose decoding) as
# deployable graphs: ONNX (dynamo exporter) and a torch.export program (.pt2), batch dimension dynamic.
#   pppkit-export ckpt=outputs/train/<run>/checkpoints/best.ckpt
#   pppkit-export ckpt=... formats=[onnx] opset=20 check=false
# Needs the export extra for ONNX: pip install 'pppkit[export]'.
ckpt: ???              # path to a pppkit checkpoint (best.ckpt / last.ckpt)
trust: []              # modules whose callables a checkpoint's model config may name besides pppkit's, e.g. [mypkg]
formats: [onnx, pt2]   # onnx (pppnet.onnx) and/or pt2 (pppnet.pt2, torch.export.save)
opset: 18              # ONNX opset (>= 18)
check: true            # compare each graph with eager PyTorch on example ROIs (max abs difference per output)
check_batch: 3         # ROIs in that comparison
seed: 0

verbose: false          # true: third-party INFO logging too (onnx_ir, onnxscript, Lightning's device lines)

hydra:
  run:
    dir: outputs/export/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
