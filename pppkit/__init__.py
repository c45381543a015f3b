"""pppkit: differentiable building blocks for 6D object pose estimation from polarisation images.

Subpackages (dependencies flow downwards only):

- :mod:`pppkit.polar`, :mod:`pppkit.geometry` — physics and pose parameterisations;
- :mod:`pppkit.pnp`, :mod:`pppkit.losses`, :mod:`pppkit.metrics`, :mod:`pppkit.io` — solvers,
  training objectives, evaluation and BOP file formats;
- :mod:`pppkit.data`, :mod:`pppkit.models` — simulator/datasets and PPP-Net;
- :mod:`pppkit.config` — config helpers: plain data, trusted instantiation, config differences;
- :mod:`pppkit.inference` — checkpoints, ROI inference, the :class:`~pppkit.inference.Predictor`
  (no Lightning, no simulator);
- :mod:`pppkit.training` — the LightningModule, its curricula, schedules and trainer assembly;
- :mod:`pppkit.reporting` — test-set evaluation, reports, pictures, learning curves;
- :mod:`pppkit.apps` — the Hydra entry points (train, eval, render, export, demo);
- :mod:`pppkit.study` — a matrix of training runs through Hydra multirun, aggregated.
"""

from pppkit._errors import MissingFileError, UserError

__version__ = "0.1.0"
__all__ = ["MissingFileError", "UserError", "__version__"]
