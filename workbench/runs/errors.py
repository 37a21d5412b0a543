"""The errors of a run that are the user's to fix, in one module (docs/design.md, "Config").

A :class:`ConfigError` is reported as one line naming the config key (``catalog.cluster.selection.n_order``,
``data.n_samples``, ``n_random_models``), recorded in the summary, and ends the application with exit code 2;
nothing is computed after it.
"""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration mistake (unknown pipeline or key, bad data setting, unusable output location)."""
