"""The torch RBF-NARX baseline (Du, Lam & Zhang 2006): the parts of a fit (``parts``, no torch), the network
(``network``), the fitted model and its persistence (``fitted``), training (``training``) and the device helpers.

The only package that imports torch (with its pipeline adapter ``workbench.pipelines.rbf``), in its modules:
importing the package itself, or :mod:`workbench.rbf.parts`, does not (a configuration is built and checked
without torch).
"""
