"""How a model was chosen: ERR per selected term, the criterion curve, cluster-coefficient histories, the
simulation-error selection history (``sem``) and the training loss of a network."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr

from workbench.tracking import paths as P
from workbench.tracking.frame import AXES_COLOR
from workbench.tracking.style import CLUSTER_PALETTE, MEASURED_COLOR, _rgba, _series, _style, viewer_safe


def log_selection(rec: rr.RecordingStream, pipe: str, fitted: Any, color: Sequence[int]) -> bool:
    """ERR per selected term, the criterion curve with the chosen size, cluster coefficient histories."""
    sel = fitted.steps.selection
    if sel is None:
        return False
    err = np.asarray(sel.err, dtype=np.float64)
    rec.log(P.selection_err(pipe), rr.BarChart(err, color=_rgba(color)), static=True)
    with np.errstate(divide="ignore"):  # the first term takes ~99 %: the display shows log10 ERR
        rec.log(
            P.selection_err_log10(pipe), rr.BarChart(np.log10(np.maximum(err, 1e-16)), color=_rgba(color)), static=True
        )
    crit = np.asarray(sel.criteria[sel.criterion], dtype=np.float64)
    sizes = np.arange(1, crit.size + 1, dtype=np.int64)
    idx = [rr.TimeColumn(P.N_TERMS, sequence=sizes), rr.TimeColumn(P.SAMPLE, sequence=sizes)]
    _style(rec, P.selection_criterion(pipe), f"{pipe} {sel.criterion.upper()}", color, 2.0)
    _series(rec, P.selection_criterion(pipe), idx, crit)
    k = int(sel.chosen_size)
    if 1 <= k <= crit.size:
        rec.log(
            P.selection_chosen(pipe),
            rr.SeriesPoints(colors=[_rgba(MEASURED_COLOR)], names=[f"chosen: {k} terms"], marker_sizes=[6.0]),
            static=True,
        )
        one = np.array([k], dtype=np.int64)
        _series(
            rec,
            P.selection_chosen(pipe),
            [rr.TimeColumn(P.N_TERMS, sequence=one), rr.TimeColumn(P.SAMPLE, sequence=one)],
            crit[k - 1 : k],
        )
    ev = fitted.steps.evolution
    if ev is not None:
        hist = np.asarray(ev.history, dtype=np.float64)
        sizes = np.asarray(ev.sizes, dtype=np.int64)
        genuine = [c for c in ev.clusters if str(ev.verdicts.get(c, "")).startswith("genuine")]
        for j, cl in enumerate(ev.clusters):
            verdict = str(ev.verdicts.get(cl, ""))
            path = P.cluster_coefficient(pipe, str(cl))
            if verdict.startswith("genuine"):
                c = CLUSTER_PALETTE[genuine.index(cl) % len(CLUSTER_PALETTE)]
                rec.log(path, rr.SeriesLines(colors=[_rgba(c)], names=[f"Σ {cl}"], widths=[2.0]), static=True)
            else:
                rec.log(
                    path,
                    rr.SeriesLines(
                        colors=[_rgba(AXES_COLOR, 200)],
                        names=[f"Σ {cl} ({verdict.split(':')[0] or 'not kept'})"],
                        widths=[1.0],
                    ),
                    static=True,
                )
            ok = np.isfinite(hist[:, j])  # NaN before the cluster enters (and NaN != NaN for rrd compare)
            if ok.any():
                _series(
                    rec,
                    path,
                    [rr.TimeColumn(P.N_TERMS, sequence=sizes[ok]), rr.TimeColumn(P.SAMPLE, sequence=sizes[ok])],
                    hist[ok, j],
                )
    return True


def log_sem(rec: rr.RecordingStream, pipe: str, fitted: Any, color: Sequence[int]) -> bool:
    """The simulation-error selection history: free-run MSE after every step, each step a marker named by
    its action and term (``+ y(k-1)``, ``− x2(k-1)^3``), the chosen step marked."""
    sem = fitted.steps.sem
    if sem is None:
        return False
    steps = np.arange(len(sem.history), dtype=np.int64)
    mse = np.array([h.mse for h in sem.history], dtype=np.float64)
    ok = np.isfinite(mse)
    idx = lambda k: [rr.TimeColumn(P.SEM_STEP, sequence=k), rr.TimeColumn(P.SAMPLE, sequence=k)]
    _style(rec, P.sem_history(pipe, "mse"), f"{pipe}: free-run MSE after each step", color, 2.0)
    if ok.any():
        _series(rec, P.sem_history(pipe, "mse"), idx(steps[ok]), mse[ok])
    for action, sign, c in (("added", "+", color), ("pruned", "−", AXES_COLOR)):
        k = np.array([h.step for h in sem.history if h.action == action and np.isfinite(h.mse)], dtype=np.int64)
        rec.log(
            P.sem_history(pipe, action),
            rr.SeriesPoints(colors=[_rgba(c)], names=[f"term {action}"], marker_sizes=[5.0]),
            static=True,
        )
        if k.size:
            _series(rec, P.sem_history(pipe, action), idx(k), mse[k])
    ch = int(sem.chosen_step)
    rec.log(
        P.sem_history(pipe, "chosen"),
        rr.SeriesPoints(
            colors=[_rgba(MEASURED_COLOR)], marker_sizes=[8.0], names=[f"chosen: step {ch}, {len(sem.terms)} terms"]
        ),
        static=True,
    )
    if 0 <= ch < mse.size and np.isfinite(mse[ch]):
        _series(rec, P.sem_history(pipe, "chosen"), idx(np.array([ch], dtype=np.int64)), mse[ch : ch + 1])
    lines = ["| step | action | term | free-run MSE | criterion |", "|---|---|---|---|---|"]
    lines += [
        f"| {h.step} | {h.action} | {'' if h.term is None else f'`{h.term}`'} | {h.mse:.4g} | {h.criterion:.4g} |"
        for h in sem.history
    ]
    rec.log(
        P.sem_history(pipe, "table"),
        rr.TextDocument(
            viewer_safe(f"### {pipe}: simulation-error selection\n\n" + "\n".join(lines) + f"\n\n{sem.message}\n"),
            media_type=rr.MediaType.MARKDOWN,
        ),
        static=True,
    )
    return True


def log_training(rec: rr.RecordingStream, pipe: str, fitted: Any, color: Sequence[int]) -> bool:
    """Log a network's train and held-out loss per epoch (``fitted.loss_history_``; the legend notes where
    the free-run phase starts); False when the model has no loss history.
    """
    hist = fitted.loss_history_
    if not hist or "epoch" not in hist:
        return False
    epochs = np.asarray(hist["epoch"], dtype=np.int64)
    idx = [rr.TimeColumn(P.EPOCH, sequence=epochs), rr.TimeColumn(P.SAMPLE, sequence=epochs)]
    phase = np.asarray(hist.get("phase", np.zeros(epochs.size)))
    free = epochs[phase > 0]
    note = f" (free run from epoch {int(free[0])})" if free.size else ""
    for which, c, w in (("train", color, 1.5), ("heldout", MEASURED_COLOR, 2.0)):
        if which in hist:
            _style(rec, P.training_loss(pipe, which), f"{pipe} {which} loss{note}", c, w)
            _series(rec, P.training_loss(pipe, which), idx, np.asarray(hist[which], dtype=np.float64))
    return True
