"""RBF at scale (issue 14, part 6): bounded epochs, batched held-out free run, time budget, ETA, lags.

Behaviour, not only that it runs: epochs cover every row once, segments cover the held-out tail once and
give the free-run MSE of independent runs, a known NARX system is learnt one step ahead (and its lag
order matters), the budget stops training with a usable model, the log carries elapsed time and ETA.
"""

from __future__ import annotations

import logging
import math
import re

import numpy as np
import pytest
import torch

from workbench.data import Dataset
from workbench.pipelines.rbf import RBFPipeline
from workbench.rbf import training as T
from workbench.rbf.kmeans import kmeans, sq_distances
from workbench.rbf.network import RBFNet, input_lags, lagged_regressors
from workbench.rbf.parts import FreeRun, Network, OneStep, Stopping

DT = 0.01
FAST = dict(
    network__n_centers=10,
    one_step__epochs=60,
    free_run__epochs=5,
    free_run__window=40,
    free_run__tbptt=20,
    stopping__patience=60,
    runtime__log_every=0,
    one_step__lr=0.02,
)


def rbf(**params: object) -> RBFPipeline:
    """An RBF pipeline with constructor parameters and part fields (``part__field``) set by name."""
    return RBFPipeline().set_params(**params)


def second_order(n: int, seed: int, name: str = "so") -> Dataset:
    """y(k) = 1.3 y(k-1) − 0.6 y(k-2) + 0.5 tanh(u(k-1)) + 0.2 u(k-2) u(k-1)², u smooth noise in [-1, 1]."""
    rng = np.random.default_rng(seed)
    w = np.convolve(rng.standard_normal(n + 4), np.ones(5) / 5, mode="valid")[:n]
    u = w / np.max(np.abs(w))
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 1.3 * y[k - 1] - 0.6 * y[k - 2] + 0.5 * np.tanh(u[k - 1]) + 0.2 * u[k - 2] * u[k - 1] ** 2
    return Dataset(name=name, t=np.arange(n) * DT, inputs={"u": u}, output=y, output_name="y")


def _rrse(y: np.ndarray, yh: np.ndarray, skip: int) -> float:
    e, d = y[skip:] - yh[skip:], y[skip:] - y[skip:].mean()
    return float(np.sqrt(np.sum(e**2) / np.sum(d**2)))


# ------------------------------------------------------------------ epochs, windows, segments
@pytest.mark.parametrize(
    "n,bs,mb,n_batches,size",
    [(1000, 64, 8, 8, 125), (1000, 64, None, 16, 64), (1000, 64, 100, 16, 64), (7, 64, 4, 1, 7)],
)
def test_epoch_batches_cover_every_row_once(n, bs, mb, n_batches, size) -> None:
    g = torch.Generator().manual_seed(0)
    batches = T.epoch_batches(n, bs, mb, g)
    assert len(batches) == n_batches and batches[0].numel() == size
    assert torch.equal(torch.cat(batches).sort().values, torch.arange(n))
    assert not torch.equal(torch.cat(batches), torch.arange(n)) or n < 8  # shuffled


def test_window_starts_tile_the_training_part() -> None:
    g = torch.Generator().manual_seed(1)
    split, lag, W = 5000, 3, 150
    all_starts, _ = T.window_starts(split, lag, W, None, g)
    starts, w = T.window_starts(split, lag, W, 16, g)
    assert w == W and starts.numel() == 16
    for s in (all_starts, starts):
        assert int(s.min()) >= lag and int(s.max()) + W <= split  # windows inside the training part
        assert torch.all(torch.diff(s) >= W)  # disjoint, sorted
    assert all_starts.numel() >= (split - lag) // W - 1  # all but a part of one window of the tiling
    short, w = T.window_starts(20, 3, 150, 16, g)  # a record shorter than a window: one window
    assert short.tolist() == [3] and w == 17


@pytest.mark.parametrize(
    "split,n,seg", [(800, 1000, 50), (800, 1000, 70), (800, 1000, None), (800, 1000, 500), (10, 11, 3)]
)
def test_heldout_segments_cover_the_tail_once(split, n, seg) -> None:
    starts, length, skip = T.heldout_segments(split, n, seg)
    count = np.zeros(n, dtype=int)
    for i, s in enumerate(starts.tolist()):
        lo = s + (skip if i == len(starts) - 1 else 0)
        count[lo : s + length] += 1
    assert count[:split].sum() == 0 and np.all(count[split:] == 1)
    assert seg is None or length <= seg


def _small_fit(**kw):
    return rbf(ylag=2, xlag=2, seed=0, **{**FAST, **kw}).fit(second_order(600, 0))


def test_segmented_heldout_free_run_equals_independent_runs() -> None:
    """The batched held-out score equals the MSE of separate free runs (one per segment, each from the
    measured outputs before it) computed with the public ``simulate_batch``."""
    f = _small_fit(free_run__epochs=0)
    ds = second_order(600, 0)
    s = T.TrainingSettings(
        ylag=2,
        xlag=2,
        network=Network(n_centers=10, width_init=2.0, linear=True, ridge=1e-6),
        one_step=OneStep(epochs=1, lr=0.01, batch_size=64),
        free_run=FreeRun(epochs=0, lr=0.01, window=40, tbptt=20, heldout_window=35),
        stopping=Stopping(validation_fraction=0.2, patience=1),
        seed=0,
        log_every=0,
        device=torch.device("cpu"),
    )
    data = T.standardise(ds.output, ds.input_matrix, s)
    tr = T.Trainer(f, data, ds.output, ds.input_matrix, s)
    Ut = T._tensor(ds.input_matrix, s.device)[None]
    ys = T._tensor((ds.output - data.y_mean) / data.y_std, s.device)
    got = tr._heldout_free_run(Ut, ys)
    starts, length, skip = T.heldout_segments(data.split, len(ds), 35)
    sq = []
    for i, st in enumerate(starts.tolist()):
        u = ds.input_matrix[st - 2 : st + length][None]
        y, _ = f.simulate_batch(u, ds.output[st - 2 : st][None])
        e = (y[0, 2:] - ds.output[st : st + length]) / data.y_std
        sq.append(e[skip:] if i == len(starts) - 1 else e)
    want = float(np.mean(np.concatenate(sq) ** 2))
    assert math.isclose(got, want, rel_tol=1e-10)
    # one segment: the plain free run over the whole tail
    s1 = T.TrainingSettings(**{**s.__dict__, "free_run": s.free_run.replace(heldout_window=None)})
    one = T.Trainer(f, data, ds.output, ds.input_matrix, s1)._heldout_free_run(Ut, ys)
    y, _ = f.simulate_batch(ds.input_matrix[data.split - 2 :][None], ds.output[data.split - 2 : data.split][None])
    assert math.isclose(one, float(np.mean(((y[0, 2:] - ds.output[data.split :]) / data.y_std) ** 2)), rel_tol=1e-10)


# ------------------------------------------------------------------ the numbers
def test_gemm_distances_equal_the_broadcast_form() -> None:
    g = torch.Generator().manual_seed(2)
    c = torch.randn(7, 4, generator=g, dtype=torch.float64)
    lw = 0.3 * torch.randn(7, 4, generator=g, dtype=torch.float64)
    net = RBFNet(c, lw, torch.randn(7, dtype=torch.float64, generator=g), torch.tensor(0.1, dtype=torch.float64))
    z = 2 * torch.randn(50, 4, generator=g, dtype=torch.float64)
    ref = (((z[:, None, :] - c) * torch.exp(-lw)) ** 2).sum(-1)
    torch.testing.assert_close(net.sqdist(z), ref, rtol=0, atol=1e-12)
    torch.testing.assert_close(
        net.sqdist(z[:, 1:3], slice(1, 3)),
        (((z[:, None, 1:3] - c[:, 1:3]) * torch.exp(-lw[:, 1:3])) ** 2).sum(-1),
        rtol=0,
        atol=1e-12,
    )
    X, C = z.numpy(), c.numpy()
    np.testing.assert_allclose(sq_distances(X, C), ((X[:, None] - C[None]) ** 2).sum(-1), rtol=0, atol=1e-12)


def test_kmeans_is_a_lloyd_fixed_point_and_subsample_is_deterministic() -> None:
    rng = np.random.default_rng(3)
    true = np.array([[0.0, 0.0], [0.0, 4.0], [4.0, 0.0], [4.0, 4.0]])  # lexicographic order
    X = np.concatenate([c + 0.2 * rng.standard_normal((3000, 2)) for c in true])
    C = kmeans(X, 4, seed=0, max_points=None)
    lab = np.argmin(((X[:, None] - C[None]) ** 2).sum(-1), axis=1)  # brute force
    np.testing.assert_allclose(C, np.array([X[lab == i].mean(axis=0) for i in range(4)]), atol=1e-12)
    a, b = kmeans(X, 4, seed=5, max_points=500), kmeans(X, 4, seed=5, max_points=500)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a[np.lexsort(np.round(a).T[::-1])], true, atol=0.05)  # the subsample finds the clusters
    with pytest.raises(ValueError, match="max_points"):
        kmeans(X, 4, max_points=3)


def test_known_second_order_narx_is_learnt_and_its_lag_order_matters() -> None:
    """One-step RRSE on fresh data: < 0.05 with the true lags (2, 2); lag 1 cannot represent the system."""
    train, test = second_order(2000, 0, "train"), second_order(800, 1, "test")
    kw = {**FAST, "one_step__epochs": 150, "free_run__epochs": 0, "stopping__patience": 150, "network__n_centers": 12}
    good = rbf(ylag=2, xlag=2, **kw).fit(train)
    bad = rbf(ylag=1, xlag=1, **kw).fit(train)
    e_good = _rrse(test.output, good.predict_one_step(test), 2)
    e_bad = _rrse(test.output, bad.predict_one_step(test), 2)
    assert e_good < 0.05, e_good
    assert e_bad > 4 * e_good, (e_good, e_bad)


def test_per_input_lags_layout_and_errors() -> None:
    rng = np.random.default_rng(0)
    n = 300
    u, v = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for k in range(3, n):
        y[k] = 0.5 * y[k - 1] + np.tanh(u[k - 3]) + 0.3 * v[k - 1]
    ds = Dataset(name="d", t=np.arange(n) * DT, inputs={"u": u, "v": v}, output=y, output_name="y")
    f = rbf(ylag=1, xlag=[3, 1], **{**FAST, "one_step__epochs": 5, "free_run__epochs": 1}).fit(ds)
    assert f.regressor_names() == ["y(k-1)", "u(k-1)", "u(k-2)", "u(k-3)", "v(k-1)"]
    assert f.max_lag == 3 and f.n_regressors == 5 and f.xlag == [3, 1]
    X = lagged_regressors(y, np.column_stack([u, v]), 1, (3, 1))
    np.testing.assert_array_equal(X[0], [y[2], u[2], u[1], u[0], v[2]])
    np.testing.assert_allclose(f.predict_one_step(ds)[3:], f.one_step(X), rtol=0, atol=1e-13)
    sim = f.simulate(ds)  # the free run uses the same layout: a loop over the one-step map
    yl = y[:3].copy().tolist()
    for k in range(3, n):
        yl.append(f.one_step(np.array([[yl[k - 1], u[k - 1], u[k - 2], u[k - 3], v[k - 1]]]))[0])
    np.testing.assert_allclose(sim.y, yl, rtol=0, atol=1e-12)
    g = type(f).from_dict(f.to_dict(include_parameters=True))
    assert g.xlag == [3, 1] and g.regressor_names() == f.regressor_names()
    for bad, match in [
        ([3], "2 lags for 2|1 lags for 2"),
        ([3, 0], "xlag"),
        (1.5, "xlag"),
        (True, "xlag"),
        ([2, "a"], "xlag"),
    ]:
        with pytest.raises(ValueError, match=match):
            rbf(xlag=bad, **FAST).fit(ds)
    assert input_lags(2, 3) == (2, 2, 2)


# ------------------------------------------------------------------ stopping, budget, log
def test_min_improvement_stops_a_stalled_phase_but_keeps_the_lowest_loss() -> None:
    net = RBFNet(
        torch.zeros(2, 1, dtype=torch.float64),
        torch.zeros(2, 1, dtype=torch.float64),
        torch.zeros(2, dtype=torch.float64),
        torch.tensor(0.0, dtype=torch.float64),
    )
    es = T.EarlyStopping(net, patience=3, min_improvement=1e-2)
    assert not es.update(1.0, 1)
    stops = [es.update(1.0 - 1e-4 * i, 1 + i) for i in range(1, 4)]  # tiny improvements: stalled
    assert stops == [False, False, True] and es.best == pytest.approx(1.0 - 3e-4) and es.best_epoch == 4
    es0 = T.EarlyStopping(net, patience=3)
    assert not any(es0.update(1.0 - 1e-4 * i, i) for i in range(1, 10))  # without a threshold: never stalls


def test_time_budget_stops_with_a_usable_model(caplog) -> None:
    ds = second_order(800, 0)
    with caplog.at_level(logging.INFO, logger="workbench.rbf"):
        f = rbf(
            ylag=2,
            xlag=2,
            **{**FAST, "one_step__epochs": 100_000, "stopping__patience": 100_000},
            stopping__time_budget_s=0.5,
        ).fit(ds)
    tr = f.training_
    assert tr.success and tr.stopped_early
    assert "time budget" in tr.message and "time_budget_s=0.5" in tr.message
    assert tr.epochs_one_step < 100_000 and tr.epochs_free_run == 0
    assert tr.fit_time_s < 60.0  # stops at the end of the epoch that crossed the budget (100k epochs: hours)
    assert math.isfinite(tr.best_heldout)
    sim = f.simulate(second_order(300, 1))
    assert not sim.diverged and np.all(np.isfinite(sim.y))
    assert any("time budget" in r.getMessage() for r in caplog.records if r.name == "workbench.rbf")
    # a budget smaller than the initialisation: no epoch at all, the least-squares initial network
    g = rbf(ylag=2, xlag=2, **FAST, stopping__time_budget_s=1e-9).fit(ds)
    assert g.training_.success and g.training_.epochs_one_step == 0 and g.training_.best_epoch == 0
    assert np.all(np.isfinite(g.simulate(second_order(300, 1)).y))
    with pytest.raises(ValueError, match="time_budget_s"):
        rbf(**FAST, stopping__time_budget_s=0).fit(ds)


def test_log_reports_progress_elapsed_and_eta(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="workbench.rbf"):
        rbf(
            ylag=2,
            xlag=2,
            **{
                **FAST,
                "one_step__epochs": 8,
                "free_run__epochs": 4,
                "runtime__log_every": 2,
                "stopping__patience": 100,
            },
        ).fit(second_order(400, 0))
    lines = [r.getMessage() for r in caplog.records if r.name == "workbench.rbf" and "rbf epoch" in r.getMessage()]
    pat = re.compile(
        r"rbf epoch (\d+) \((one-step|free-run) (\d+)/(\d+)\): train loss \S+, held-out loss \S+, "
        r"elapsed ([\d.]+) s, ETA ([\d.]+) s"
    )
    parsed = [pat.match(m) for m in lines]
    assert all(parsed) and len(parsed) == 6, lines
    rows = [(int(m[1]), m[2], int(m[3]), int(m[4]), float(m[5]), float(m[6])) for m in parsed]
    assert [r[0] for r in rows] == [2, 4, 6, 8, 10, 12]
    assert [(r[1], r[2], r[3]) for r in rows[:4]] == [
        ("one-step", 2, 8),
        ("one-step", 4, 8),
        ("one-step", 6, 8),
        ("one-step", 8, 8),
    ]
    assert [(r[1], r[2], r[3]) for r in rows[4:]] == [("free-run", 2, 4), ("free-run", 4, 4)]
    elapsed = [r[4] for r in rows]
    assert elapsed == sorted(elapsed)
    assert rows[3][5] == 0.0 and rows[5][5] == 0.0  # nothing left at the last epoch of a phase
    # ETA = remaining epochs x the phase's mean epoch time so far: bounded by the phase's elapsed time so far
    assert rows[0][5] <= 3 * elapsed[0] + 0.2
    # the one-step phase's ETA says that the free-run phase follows and is not in it; the last phase says nothing
    assert all("then up to 4 free-run epochs, timed once they start" in m for m in lines[:4]), lines[:4]
    assert not any("then" in m for m in lines[4:]), lines[4:]


def test_bounded_epochs_are_deterministic() -> None:
    ds = second_order(900, 2)
    kw = dict(
        FAST,
        one_step__epochs=6,
        free_run__epochs=3,
        one_step__max_batches=3,
        free_run__windows_per_epoch=4,
        free_run__heldout_window=25,
    )
    a, b = rbf(ylag=2, xlag=2, **kw).fit(ds), rbf(ylag=2, xlag=2, **kw).fit(ds)
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    for k in a.loss_history_:
        np.testing.assert_array_equal(a.loss_history_[k], b.loss_history_[k])


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"one_step__max_batches": 0}, "max_batches"),
        ({"free_run__windows_per_epoch": 0}, "windows_per"),
        ({"free_run__heldout_window": -1}, "heldout_window"),
        ({"network__kmeans_points": 3}, "kmeans_points"),
        ({"stopping__min_improvement": 1.0}, "min_improvement"),
        ({"stopping__time_budget_s": "soon"}, "time_budget_s"),
    ],
)
def test_bad_scale_parameters(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        rbf(**{**FAST, **kw}).fit(second_order(200, 0))


def test_config_takes_per_input_lags_and_budget(compose_cfg) -> None:
    from hydra.utils import instantiate

    overrides = [
        "catalog.rbf.xlag=[1,2,1]",
        "catalog.rbf.stopping.time_budget_s=null",
        "catalog.rbf.one_step.max_batches=8",
    ]
    p = instantiate(compose_cfg(overrides).catalog.rbf, _convert_="all")
    assert isinstance(p, RBFPipeline) and p.xlag == [1, 2, 1]
    assert p.stopping.time_budget_s is None and p.one_step.max_batches == 8
    default = instantiate(compose_cfg([]).catalog.rbf, _convert_="all")
    assert default.get_params() == {**RBFPipeline().get_params(), "seed": default.seed}  # the constructor's defaults
    with pytest.raises(Exception, match="time_budget_s"):
        compose_cfg(["catalog.rbf.stopping.time_budget_s=soon"])
    with pytest.raises(Exception, match="time_budget_s"):
        compose_cfg(["catalog.rbf.time_budget_s=120"])  # the flat key of earlier versions: unknown
