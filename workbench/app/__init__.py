"""The application layer: the only importer of Hydra/OmegaConf (docs/design.md, "Layers").

Schemas (:mod:`~workbench.app.schema`), config -> objects (:mod:`~workbench.app.config`), output writers
(:mod:`~workbench.app.outputs`, :mod:`~workbench.app.sweep_outputs`), Hydra callbacks
(:mod:`~workbench.app.callbacks`), the paper reproduction (:mod:`~workbench.app.reproduction`) and the
command lines (:mod:`~workbench.app.main`: ``run(cfg)``).
"""
