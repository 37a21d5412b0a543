"""The torch RBF-NARX baseline (Du, Lam & Zhang 2006): network, fitted model + persistence, training.

The only package that imports torch (with its pipeline adapter ``workbench.pipelines.rbf``).
"""

from workbench.rbf.fitted import MODEL_KIND, MODEL_VERSION, RBFFitted
from workbench.rbf.kmeans import kmeans
from workbench.rbf.network import RBFNet

__all__ = ["MODEL_KIND", "MODEL_VERSION", "RBFFitted", "RBFNet", "kmeans"]
