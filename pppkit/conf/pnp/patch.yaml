# Primary pose solver: the learned Patch-PnP head (pose in one forward pass).
# Both solvers are always evaluated side by side; `primary` picks the one that is monitored for the
# best checkpoint, drawn in the box overlays and returned first by the Predictor.
primary: patch
methods: [patch, ransac]
ransac:                # classical baseline: OpenCV RANSAC-PnP on the predicted NOCS + mask
  mask_threshold: 0.5    # cells whose predicted mask (coverage, with data.roi.targets=coverage) exceeds it give correspondences
  reproj_threshold: 2.0  # px in the full image
  iterations: 200
  confidence: 0.99
  method: epnp
  refine_lm: true
  usac: null             # null: classic RANSAC; or an OpenCV USAC estimator (magsac, accurate, prosac, ...)
