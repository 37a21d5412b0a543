"""The workbench's colours: one fixed colour per known pipeline, the same in every recording and every figure
(``workbench.tracking.style`` and ``workbench.figures`` both read them; neither imports the other).

Okabe–Ito (colour-blind safe) for the pipelines; 12 hues for runs and cluster histories; RGB 0–255.
"""

from __future__ import annotations

from collections.abc import Iterable

PALETTE = ((230, 159, 0), (86, 180, 233), (0, 158, 115), (204, 121, 167), (213, 94, 0), (240, 228, 66), (0, 114, 178))
# 12 distinguishable hues for the cluster-coefficient histories and the runs of a sweep (spurious clusters are grey)
CLUSTER_PALETTE = (
    (230, 159, 0),
    (86, 180, 233),
    (0, 158, 115),
    (240, 228, 66),
    (0, 114, 178),
    (213, 94, 0),
    (204, 121, 167),
    (255, 255, 255),
    (160, 110, 235),
    (140, 220, 120),
    (255, 130, 130),
    (120, 240, 240),
)
KNOWN = {"classical": 0, "cluster": 1, "rbf": 2, "sem": 3, "cluster_bic": 4, "arx": 5, "oe": 6}
#: the measured record on the viewer's dark background (figures on paper draw it black)
MEASURED_COLOR = (235, 235, 235)
BRANCH_COLORS = {"loading": (220, 60, 60), "unloading": (160, 110, 235)}


def pipeline_colors(names: Iterable[str]) -> dict[str, tuple[int, int, int]]:
    """Colour per pipeline: fixed for known names, then the free palette entries in order."""
    names = list(names)
    used = {KNOWN[n] for n in names if n in KNOWN}
    free = [i for i in range(len(PALETTE)) if i not in used] or list(range(len(PALETTE)))
    out, j = {}, 0
    for n in names:
        if n in KNOWN:
            out[n] = PALETTE[KNOWN[n]]
        else:
            out[n] = PALETTE[free[j % len(free)]]
            j += 1
    return out
