"""Entity paths and timelines of the recordings, in one place.

Per run (``recording.rrd``)::

    /data/<set>/input/<name>                 measured inputs (Scalars, physical units)
    /data/<set>/aux/<name>                   recorded channels that are not model inputs (e.g. x, z)
    /data/<set>/output                       measured output F [N]
    /pipelines/<name>/<set>/simulated        free-run simulation F [N], up to the divergence sample
    /pipelines/<name>/<set>/error            measured − simulated [N], up to the divergence sample
    /pipelines/<name>/<set>/{simulated,error}/diverged   one marker point where a free run diverged
    /loops/<set>/<plane>/measured            x–y loop (LineStrips2D, normalised units), plane "<y>-<x>" for
                                             each loop pair of the data ("F-x", "F-v" for the damper)
    /loops/<set>/<plane>/<name>              the pipeline's loop in the same plane
    /loops/<set>/<plane>/axes                axis lines (and /labels)
    /loops/<set>/<plane>/legend              coloured points naming the curves
    /equilibria/<name>/<branch>/{stable,unstable}   bounding structure H in the v–F plane
    /equilibria/<name>/axes
    /selection/<name>/err                    ERR of each selected term (BarChart, selection order)
    /selection/<name>/err_log10              the same, log10 (what the view shows: the first term takes ~99 %)
    /selection/<name>/criterion              information criterion vs number of terms
    /selection/<name>/chosen                 the chosen size (one point on the criterion curve)
    /selection/<name>/cluster_coefficients/<cluster>   cluster coefficient over the nested models
    /training/<name>/loss/{train,heldout}    RBF loss per epoch
    /equilibria/<name>/<branch>/band         ȳ ± 1.96 s.e. along the stable parts (delta method)
    /validation/residuals/<name>/<predictor>/<function[_input]>/{inside,outside,untested,band,bound,axes,legend}
                                             a Billings–Voon correlation function: bars per lag, 95 % band
    /validation/k_step/<set>/<name>          RRSE of the k-step prediction against k (last point: free run)
    /models/<name>                           equation / architecture (markdown)
    /summary                                 the comparison table (markdown)

Sweep (``sweep.rrd``)::

    /metrics/<metric>/<set>/<pipeline>/runs  one point per job against the swept parameter
    /metrics/<metric>/<set>/<pipeline>/mean  mean over seeds per setting
    /metrics/<metric>/<set>/<pipeline>/diverged   diverged runs, drawn at the top of the axis
    /loops/<set>/<plane>/legend/<pipeline>   the runs' key of each pipeline's loop view
    /runs/<run id>/loops/<set>/<plane>/<pipeline>
    /runs/<run id>/pipelines/<pipeline>/<set>/error            (up to the divergence sample)
    /runs/<run id>/pipelines/<pipeline>/<set>/error/diverged   the divergence marker
    /summary                                 sweep.md

Every part that is not a fixed word is escaped with ``rr.escape_entity_path_part``
(cluster names such as ``x1^2*x2`` or inputs such as ``sign(v)`` contain characters
that entity paths reserve).
"""

from __future__ import annotations

import rerun as rr

# timelines
SAMPLE = "sample"  # sample index k of a record
TIME = "time"  # seconds from the start of the record (duration timeline)
N_TERMS = "n_terms"  # size of a nested model in a selection
EPOCH = "epoch"  # training epoch
SEM_STEP = "sem_step"  # step of a simulation-error selection (a term added or pruned)
JOB = "job"  # job number of a multirun
STEPS_AHEAD = "steps_ahead"  # prediction horizon k of a k-step-ahead prediction

PLANES = ("F-x", "F-v")  # the damper's planes (others come from the data's loop pairs)
LOOP_INDEX = "loop_index"  # AnyValues on /loops/<set>/<plane>: the loop pair's position in the data's order
MEASURED = "measured"
AXES = "axes"
LEGEND = "legend"
BRANCH_PARTS = ("stable", "unstable")


def _p(part: str) -> str:
    return rr.escape_entity_path_part(str(part))


# -- per run -------------------------------------------------------------------------


def data_input(set_name: str, name: str) -> str:
    """``/data/<set>/input/<name>``: a measured input of a record (physical units)."""
    return f"/data/{_p(set_name)}/input/{_p(name)}"


def data_aux(set_name: str, name: str) -> str:
    """``/data/<set>/aux/<name>``: a recorded channel that is not a model input (e.g. the damper's x, z)."""
    return f"/data/{_p(set_name)}/aux/{_p(name)}"


def data_output(set_name: str) -> str:
    """``/data/<set>/output``: the measured output of a record (physical units)."""
    return f"/data/{_p(set_name)}/output"


def data_set(set_name: str) -> str:
    """``/data/<set>``: the root of one record's measured channels."""
    return f"/data/{_p(set_name)}"


def simulated(pipeline: str, set_name: str) -> str:
    """``/pipelines/<name>/<set>/simulated``: a pipeline's free-run simulation of a record, physical units."""
    return f"/pipelines/{_p(pipeline)}/{_p(set_name)}/simulated"


def unrefined(pipeline: str, set_name: str) -> str:
    """Free run of a refined pipeline's model *before* simulation-error refinement (the overlay)."""
    return f"/pipelines/{_p(pipeline)}/{_p(set_name)}/unrefined"


def error(pipeline: str, set_name: str) -> str:
    """``/pipelines/<name>/<set>/error``: measured − simulated output of a pipeline on a record, physical units."""
    return f"/pipelines/{_p(pipeline)}/{_p(set_name)}/error"


DIVERGED = "diverged"


def diverged(series: str) -> str:
    """The divergence marker of a series entity (``simulated``, ``error`` or a sweep's run error)."""
    return f"{series}/{DIVERGED}"


def loop_plane(set_name: str, plane: str) -> str:
    """``/loops/<set>/<plane>``: the root of one loop plane (``plane`` "<y>-<x>", e.g. ``"F-v"``)."""
    return f"/loops/{_p(set_name)}/{_p(plane)}"


def loop(set_name: str, plane: str, who: str) -> str:
    """``who`` is ``MEASURED``, ``AXES`` or a pipeline name."""
    return f"{loop_plane(set_name, plane)}/{_p(who)}"


def loop_legend(set_name: str, plane: str, who: str | None = None) -> str:
    """The 2-D legend of a loop plane (a sweep keys each pipeline's view: ``who``)."""
    base = loop(set_name, plane, LEGEND)
    return base if who is None else f"{base}/{_p(who)}"


def equilibria_root(pipeline: str) -> str:
    """``/equilibria/<name>``: the root of a pipeline's bounding structure H (v–F plane)."""
    return f"/equilibria/{_p(pipeline)}"


def equilibria(pipeline: str, branch: str, part: str | None = None) -> str:
    """``/equilibria/<name>/<branch>[/<part>]``: a branch of the bounding structure, ``part`` ``stable``,
    ``unstable`` or ``band`` (the ±1.96 s.e. band), or the branch's root without one.
    """
    base = f"{equilibria_root(pipeline)}/{_p(branch)}"
    return base if part is None else f"{base}/{_p(part)}"


def selection_root(pipeline: str) -> str:
    """``/selection/<name>``: the root of a pipeline's structure-selection views."""
    return f"/selection/{_p(pipeline)}"


def selection_err(pipeline: str) -> str:
    """``/selection/<name>/err``: ERR of each selected term, in selection order (bar chart)."""
    return f"{selection_root(pipeline)}/err"


def selection_err_log10(pipeline: str) -> str:
    """``/selection/<name>/err_log10``: log10 of the ERR per term (what the view shows)."""
    return f"{selection_root(pipeline)}/err_log10"


def selection_criterion(pipeline: str) -> str:
    """``/selection/<name>/criterion``: the information criterion against the number of terms."""
    return f"{selection_root(pipeline)}/criterion"


def selection_chosen(pipeline: str) -> str:
    """``/selection/<name>/chosen``: the chosen model size, one point on the criterion curve."""
    return f"{selection_root(pipeline)}/chosen"


def sem_history(pipeline: str, which: str | None = None) -> str:
    """Simulation-error selection: ``mse`` (free-run MSE after each step), ``added``/``pruned`` (markers)."""
    base = f"{selection_root(pipeline)}/sem"
    return base if which is None else f"{base}/{_p(which)}"


def cluster_coefficients(pipeline: str) -> str:
    """``/selection/<name>/cluster_coefficients``: the root of the cluster coefficients' series."""
    return f"{selection_root(pipeline)}/cluster_coefficients"


def cluster_coefficient(pipeline: str, cluster: str) -> str:
    """``/selection/<name>/cluster_coefficients/<cluster>``: one cluster coefficient over the nested
    models (timeline :data:`N_TERMS`).
    """
    return f"{cluster_coefficients(pipeline)}/{_p(cluster)}"


def training_loss(pipeline: str, which: str | None = None) -> str:
    """``/training/<name>/loss[/<which>]``: a trained network's loss per epoch, ``which`` ``train`` or
    ``heldout`` (standardised MSE), or the root without one.
    """
    base = f"/training/{_p(pipeline)}/loss"
    return base if which is None else f"{base}/{_p(which)}"


def model(pipeline: str) -> str:
    """``/models/<name>``: a pipeline's equation or architecture (markdown)."""
    return f"/models/{_p(pipeline)}"


SUMMARY = "/summary"


# -- sweep ---------------------------------------------------------------------------


def metric(metric_name: str, set_name: str, pipeline: str, part: str) -> str:
    """``part``: ``"runs"`` (one point per job) or ``"mean"`` (mean per setting)."""
    return f"/metrics/{_p(metric_name)}/{_p(set_name)}/{_p(pipeline)}/{_p(part)}"


def run_root(run_id: str) -> str:
    """``/runs/<run id>`` of a sweep recording: the root of one job's series."""
    return f"/runs/{_p(run_id)}"


def run_loop(run_id: str, set_name: str, plane: str, pipeline: str) -> str:
    """``/runs/<run id>/loops/<set>/<plane>/<pipeline>``: one job's loop of a pipeline in a sweep recording."""
    return f"{run_root(run_id)}{loop(set_name, plane, pipeline)}"


def run_error(run_id: str, set_name: str, pipeline: str) -> str:
    """``/runs/<run id>/pipelines/<pipeline>/<set>/error``: one job's simulation error in a sweep recording."""
    return f"{run_root(run_id)}{error(pipeline, set_name)}"


def residual_test(pipeline: str, predictor: str, key: str) -> str:
    """``/validation/residuals/<name>/<predictor>/<key>``: one correlation test of the residuals (``key``:
    the function and its input, e.g. ``xi_xi`` or ``u_xi_v``; docs/design.md, "Model validation: residual
    correlation tests").
    """
    return f"/validation/residuals/{_p(pipeline)}/{_p(predictor)}/{_p(key)}"


def k_step_root(set_name: str) -> str:
    """``/validation/k_step/<set>``: the root of a record's k-step-ahead RRSE curves."""
    return f"/validation/k_step/{_p(set_name)}"


def k_step(set_name: str, pipeline: str) -> str:
    """``/validation/k_step/<set>/<name>``: a pipeline's RRSE against the horizon k (last point: free run)."""
    return f"{k_step_root(set_name)}/{_p(pipeline)}"
