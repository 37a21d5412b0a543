"""The look of the figures: paper sizes and fonts, the recordings' colours (``workbench.core.palette``), axis
labels with physical units, and writing one figure as PDF and PNG.

Figures are made with ``matplotlib.figure.Figure`` (no pyplot, no GUI backend, no global state), so
writing them is safe in any process or thread.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from workbench.core.files import check_output_path, has_prefix
from workbench.core.io import publish, temporary_path
from workbench.core.palette import BRANCH_COLORS, pipeline_colors

#: a journal's column widths, inches (single column, double column)
SINGLE, DOUBLE = 3.5, 7.16
FORMATS = ("pdf", "png")
PNG_DPI = 200
MEASURED = "#000000"  # the measured record: black on paper (light grey on the viewer's dark background)
RC = {
    "font.size": 8.0,
    "axes.titlesize": 8.0,
    "axes.labelsize": 8.0,
    "legend.fontsize": 7.0,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "axes.linewidth": 0.6,
    "lines.linewidth": 1.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "pdf.fonttype": 42,  # TrueType in the PDF: text stays text (editable, searchable)
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02,
}


def styled(make: Callable[..., Any]) -> Callable[..., Any]:
    """Run a figure-making function inside the paper style (matplotlib reads rc settings when each artist
    is created, so the whole function runs in the context, not only the figure's creation)."""

    @functools.wraps(make)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        import matplotlib

        with matplotlib.rc_context(RC):
            return make(*args, **kwargs)

    return wrapper


def hex_color(rgb: Sequence[int]) -> str:
    """An RGB triple (0–255; an alpha channel ignored) as a matplotlib hex colour ``"#rrggbb"``."""
    return "#" + "".join(f"{int(c):02x}" for c in rgb[:3])


def colors(pipelines: Sequence[str]) -> dict[str, str]:
    """The recordings' colour of each pipeline (``core.palette.pipeline_colors``) as a matplotlib colour."""
    return {p: hex_color(c) for p, c in pipeline_colors(pipelines).items()}


def branch_color(name: str) -> str:
    """The hex colour of a bounding-structure branch, as the recordings draw it (grey for an unknown name)."""
    return hex_color(BRANCH_COLORS.get(name, (120, 120, 120)))


def label(name: str, units: Mapping[str, str]) -> str:
    """``"F [N]"``; a channel without a unit (or the unit ``1``) by its name alone."""
    u = units.get(name) or ""
    return f"{name} [{u}]" if u and u != "1" else name


def new_figure(width: float, height: float, nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Figure, np.ndarray]:
    """A figure of ``width`` × ``height`` inches with an (nrows, ncols) array of axes (call it inside a
    :func:`styled` function)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False, **kw)


#: the first bytes of the figure files the workbench writes: an existing file of another kind at a figure's
#: path is refused, not replaced
FIGURE_MAGIC = {
    "pdf": (b"%PDF",),
    "png": (b"\x89PNG",),
    "svg": (b"<?xml", b"<svg"),
    "eps": (b"%!PS",),
    "ps": (b"%!PS",),
}


def save(fig: Figure, out: Path, stem: str, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``out/<stem>.<format>`` for each format, each atomically; returns the paths. An
    OSError while writing (a full disk) names the figure's path; no temporary file is left."""
    import matplotlib

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out / f"{stem}.{fmt}"
        magic = FIGURE_MAGIC.get(fmt.lower())
        check_output_path(path, f"{fmt} figure", ours=None if magic is None else lambda p, m=magic: has_prefix(p, m))
        tmp = temporary_path(path, suffix=f".{fmt}")
        try:
            with matplotlib.rc_context(RC):
                fig.savefig(tmp, format=fmt, dpi=PNG_DPI if fmt == "png" else None, metadata=_metadata(fmt))
            publish(tmp, path)
        except OSError as exc:  # a full disk while matplotlib writes: the figure meant is named
            if exc.errno is None or not exc.strerror or exc.filename not in (None, tmp):
                raise
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        finally:
            Path(tmp).unlink(missing_ok=True)
        paths.append(path)
    return paths


def _metadata(fmt: str) -> dict[str, Any] | None:
    """No creation date in PDFs (the same run gives the same file)."""
    return {"CreationDate": None} if fmt == "pdf" else None


def check_formats(text: str, formats: tuple[str, ...]) -> None:
    """``--format`` must name at least one format matplotlib writes (ValueError naming the value): an empty
    list wrote nothing and exited 0, an unknown one failed only after the run had been replayed.

    Parameters
    ----------
    text : str
        The option as the user wrote it (quoted in the message).
    formats : tuple of str
        The formats parsed from it (file extensions, e.g. ``("pdf", "png")``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    supported = sorted(FigureCanvasAgg.get_supported_filetypes())
    if not formats:
        raise ValueError(f"--format {text!r} names no format; give some of {', '.join(supported)}")
    unknown = [f for f in formats if f not in supported]
    if unknown:
        raise ValueError(f"--format {text!r}: unknown format(s) {unknown}; matplotlib writes {', '.join(supported)}")
