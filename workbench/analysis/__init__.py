"""Analyses of identified models: hysteresis loops and bounding structures (:mod:`~.hysteresis`), error
metrics (:mod:`~.metrics`) and the paper's section-3 analyses (:mod:`~.paper`)."""
