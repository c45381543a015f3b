"""pppkit.apps: the Hydra entry points and what they do, as plain functions of a composed config.

- :func:`~pppkit.apps.train.run_train` (``pppkit-train``), :func:`~pppkit.apps.evaluate.run_eval`
  (``pppkit-eval``), :func:`~pppkit.apps.data.run_render` (``pppkit-render``),
  :func:`~pppkit.apps.export.run_export` (``pppkit-export``), the demo (``pppkit-demo``) and
  :func:`~pppkit.apps.annotate.annotate` (``pppkit-annotate``: :func:`pppkit.data.annotate_dataset`);
- :mod:`pppkit.apps.data` — from a ``data`` config to a rendered dataset and a DataModule;
- :mod:`pppkit.apps.cli` — the ``hydra.main`` wrappers.

Import the submodules directly: this package imports nothing, so ``--help`` stays fast.
"""
