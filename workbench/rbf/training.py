"""Training of the RBF-NARX network (docs/design.md, "RBF at scale").

(Longer than most modules: the two training phases share the trainer's state, stopping rule, clock and
history; each piece is a small class or function here.)

1. standardise the regressors and the target on the training part of the record (a held-out tail of
   ``validation_fraction`` is kept for early stopping);
2. initialise: k-means centres (on at most ``kmeans_points`` rows), constant widths, ridge least-squares
   output layer;
3. phase 1: Adam on the teacher-forced one-step MSE; an epoch is one pass over every training row in at
   most ``max_batches`` minibatches (the batch grows beyond ``batch_size`` on long records);
4. phase 2 (optional): Adam on the free-run (simulation) MSE with truncated back-propagation through time
   over at most ``windows_per_epoch`` random windows per epoch (of the windows tiling the training part);
   the held-out free run is scored in batched segments of ``heldout_window`` samples, each started from
   the measured outputs before it.

Both phases share one early-stopping rule (:class:`EarlyStopping`: keep the best parameters, stop after
``patience`` epochs without improvement), one divergence rule (:func:`diverged`) and one clock
(:class:`Clock`: elapsed time, ETA, the ``time_budget_s``). A diverging loss stops training with the best
parameters kept and ``success=False``; the time budget stops training with the best parameters kept,
``success=True`` and ``stopped_early=True``, the message saying so.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from workbench.core.results import TrainingReport
from workbench.rbf.adam import Adam
from workbench.rbf.fitted import RBFFitted
from workbench.rbf.kmeans import kmeans, sq_distances
from workbench.rbf.network import DTYPE, RBFNet, input_lags, lagged_regressors
from workbench.rbf.parts import FreeRun, Network, OneStep, Stopping

logger = logging.getLogger("workbench.rbf")

#: standardised MSE above which a training loss counts as diverged
DIVERGENCE_LOSS = 1e6
PHASES = ("one-step", "free-run")


@dataclass(frozen=True)
class TrainingSettings:
    """The checked settings of one fit (``workbench.pipelines.rbf.RBFPipeline`` documents them): the lags, the
    parts (:mod:`workbench.rbf.parts`; ``free_run.lr`` resolved), the seed, the progress interval and the device."""

    ylag: int
    xlag: int | tuple[int, ...]
    network: Network
    one_step: OneStep
    free_run: FreeRun
    stopping: Stopping
    seed: int
    log_every: int
    device: torch.device


def mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error of ``pred`` and ``target`` (same shape, standardised output units): the loss of both
    training phases and their held-out score."""
    return torch.mean((pred - target) ** 2)


def diverged(loss: float) -> bool:
    """A training loss that is non-finite or above :data:`DIVERGENCE_LOSS`."""
    return not math.isfinite(loss) or loss > DIVERGENCE_LOSS


class Clock:
    """Wall time of one fit since ``t0`` (``time.perf_counter``), the ETA of a phase, and the time budget."""

    def __init__(self, t0: float, budget_s: float | None) -> None:
        self.t0, self.budget_s = t0, budget_s
        self.phase_t0, self.phase_epochs = t0, 0

    def elapsed(self) -> float:
        """Seconds since the fit started."""
        return time.perf_counter() - self.t0

    def start_phase(self) -> None:
        """Start timing a new training phase (its epoch count back to 0)."""
        self.phase_t0, self.phase_epochs = time.perf_counter(), 0

    def tick(self) -> None:
        """One epoch of the current phase done."""
        self.phase_epochs += 1

    def eta(self, max_epochs: int) -> float:
        """Seconds until the current phase has run ``max_epochs`` epochs at its mean epoch time so far,
        capped by the time budget (early stopping may end it sooner)."""
        done = self.phase_epochs
        per = (time.perf_counter() - self.phase_t0) / done if done else math.nan
        eta = max(max_epochs - done, 0) * per
        if self.budget_s is not None:
            eta = min(eta, max(self.budget_s - self.elapsed(), 0.0))
        return eta

    def exhausted(self) -> bool:
        """Whether the time budget is spent (never without one)."""
        return self.budget_s is not None and self.elapsed() >= self.budget_s


class History:
    """Loss per epoch over both phases: epoch number, phase (0 one-step, 1 free run), train and held-out loss."""

    def __init__(self, log_every: int) -> None:
        self.log_every = log_every
        self.rows: dict[str, list[float]] = {"epoch": [], "phase": [], "train": [], "heldout": []}

    @property
    def epoch(self) -> int:
        """The number of epochs recorded so far, over both phases."""
        return len(self.rows["epoch"])

    def record(self, phase: int, train: float, heldout: float, clock: Clock, max_epochs: int, then: str = "") -> None:
        """Append one epoch; every ``log_every`` epochs an INFO line with the losses, elapsed time and the ETA
        of the phase (an upper bound: early stopping may end it sooner), and ``then``: the work that follows
        the phase and is not in that ETA (its epochs cost differently and are timed once they start)."""
        e = self.epoch + 1
        for key, v in zip(self.rows, (e, phase, train, heldout)):
            self.rows[key].append(v)
        clock.tick()
        if self.log_every and e % self.log_every == 0:
            logger.info(
                "rbf epoch %d (%s %d/%d): train loss %.6g, held-out loss %.6g, elapsed %.1f s, "
                "ETA %.1f s (this phase, at most%s)",
                e,
                PHASES[phase],
                clock.phase_epochs,
                max_epochs,
                train,
                heldout,
                clock.elapsed(),
                clock.eta(max_epochs),
                f"; then {then}" if then else "",
            )

    def arrays(self) -> dict[str, np.ndarray]:
        """The loss history as arrays (n_epochs,): ``epoch`` (1-based), ``phase`` (0 one-step, 1 free run),
        ``train`` and ``heldout`` losses (standardised MSE).
        """
        r = self.rows
        return {
            "epoch": np.asarray(r["epoch"], dtype=int),
            "phase": np.asarray(r["phase"], dtype=int),
            "train": np.asarray(r["train"], dtype=float),
            "heldout": np.asarray(r["heldout"], dtype=float),
        }


@dataclass
class EarlyStopping:
    """Keeps the parameters of the lowest loss seen; ``update`` is True after ``patience`` epochs without an
    improvement, an improvement being a loss below best·(1 − ``min_improvement``) (the best parameters
    follow every lower loss; the relative threshold only decides when the phase has stalled)."""

    net: RBFNet
    patience: int
    min_improvement: float = 0.0
    best: float = math.inf
    best_epoch: int = 0
    since: int = 0
    best_state: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.best_state = copy.deepcopy(self.net.state_dict())

    def restart(self, loss: float) -> None:
        """Start a new phase from the current parameters scored ``loss`` (best epoch kept)."""
        self.best = loss if math.isfinite(loss) else math.inf
        self.best_state = copy.deepcopy(self.net.state_dict())
        self.since = 0

    def update(self, loss: float, epoch: int) -> bool:
        """Record the loss of ``epoch``; True once ``patience`` epochs brought no improvement."""
        significant = loss < self.best * (1.0 - self.min_improvement) if math.isfinite(self.best) else loss < self.best
        if loss < self.best:
            self.best, self.best_epoch = loss, epoch
            self.best_state = copy.deepcopy(self.net.state_dict())
        self.since = 0 if significant else self.since + 1
        return self.since >= self.patience

    def restore(self) -> None:
        """Load the best parameters seen (those of ``best_epoch``, or of the phase's start) into the network."""
        self.net.load_state_dict(self.best_state)


@dataclass(frozen=True)
class Standardised:
    """Regressor rows and targets of a record, standardised on its training part.

    ``Z`` (N - L, D) rows k = L..N-1, ``T`` (N - L,) standardised targets; rows ``< n_train`` train,
    the rest is the held-out tail (``n_hold`` samples).
    """

    Z: np.ndarray
    T: np.ndarray
    n_train: int
    split: int
    n_hold: int
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float


def max_lag(s: TrainingSettings, n_inputs: int) -> int:
    """The largest lag L of the settings' regressors (ylag and each of the ``n_inputs`` input lags): the
    samples before the first row of the regressor matrix.
    """
    return max((s.ylag, *input_lags(s.xlag, n_inputs)))


def standardise(y: np.ndarray, U: np.ndarray, s: TrainingSettings) -> Standardised:
    """Split off the held-out tail and standardise; ValueError when no training window remains."""
    L, N = max_lag(s, U.shape[1]), y.shape[0]
    n_hold = int(round(s.stopping.validation_fraction * N))
    split = N - n_hold  # rows k < split train, k >= split held out
    if split - L < 1:
        raise ValueError(
            f"empty training window: {N} samples, max lag {L}, held-out tail {n_hold} "
            f"(validation_fraction={s.stopping.validation_fraction}) leave no training sample"
        )
    if 0 < n_hold < 2:
        n_hold, split = 0, N
    X = lagged_regressors(y, U, s.ylag, s.xlag)  # rows k = L..N-1
    T = y[L:]
    Xtr, Ttr = X[: split - L], T[: split - L]
    if Xtr.shape[0] < s.network.n_centers:
        raise ValueError(f"n_centers={s.network.n_centers} exceeds the {Xtr.shape[0]} training regressors")
    x_mean, x_std = Xtr.mean(axis=0), Xtr.std(axis=0)
    x_std = np.where(x_std > 0, x_std, 1.0)  # constant column: unit scale
    y_mean, y_std = float(Ttr.mean()), float(Ttr.std())
    y_std = y_std if y_std > 0 else 1.0
    return Standardised(
        (X - x_mean) / x_std, (T - y_mean) / y_std, split - L, split, n_hold, x_mean, x_std, y_mean, y_std
    )


def _tensor(a: Any, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE, device=device)


def initial_network(Z: np.ndarray, T: np.ndarray, s: TrainingSettings) -> RBFNet:
    """k-means++ centres on ``Z`` (n, D), widths ``width_init``, output layer by ridge least squares."""
    C0 = kmeans(Z, s.network.n_centers, seed=s.seed, max_points=s.network.kmeans_points)
    lw0 = np.full_like(C0, math.log(s.network.width_init))
    Phi = np.exp(-sq_distances(Z / s.network.width_init, C0 / s.network.width_init))
    C = s.network.n_centers
    A = np.column_stack([Phi] + ([Z] if s.network.linear else []) + [np.ones(Phi.shape[0])])
    reg = s.network.ridge * max(1.0, float(np.trace(A.T @ A)) / A.shape[1]) * np.eye(A.shape[1])
    reg[-1, -1] = 0.0
    sol = np.linalg.solve(A.T @ A + reg, A.T @ T)
    dev = s.device
    return RBFNet(
        _tensor(C0, dev),
        _tensor(lw0, dev),
        _tensor(sol[:C], dev),
        _tensor(sol[-1], dev),
        _tensor(sol[C:-1], dev) if s.network.linear else None,
    )


def epoch_batches(n: int, batch_size: int, max_batches: int | None, gen: torch.Generator) -> list[torch.Tensor]:
    """Row indices of one epoch: a random permutation of range(n) cut into minibatches of
    max(batch_size, ceil(n / max_batches)) rows (the last one shorter), so every row is used once and an
    epoch has at most ``max_batches`` batches (None: no cap)."""
    bs = batch_size if max_batches is None else max(batch_size, -(-n // max_batches))
    perm = torch.randperm(n, generator=gen)
    return list(torch.split(perm, bs))


def window_starts(
    split: int, lag: int, window: int, windows_per_epoch: int | None, gen: torch.Generator
) -> tuple[torch.Tensor, int]:
    """First predicted sample of each free-run training window and the window length W.

    Windows of W = min(window, split - lag) samples tile k = lag..split-1 from a random offset; with more
    than ``windows_per_epoch`` of them, that many are drawn at random without replacement (sorted)."""
    W = min(window, split - lag)
    off = int(torch.randint(0, W, (1,), generator=gen)) if split - lag > W else 0
    stop = split - W + 1  # an offset past it leaves no whole window after it (torch.arange refuses lo > hi)
    starts = torch.arange(lag + off, stop, W) if lag + off < stop else torch.empty(0, dtype=torch.long)
    if starts.numel() == 0:
        starts = torch.tensor([lag])
    if windows_per_epoch is not None and starts.numel() > windows_per_epoch:
        pick = torch.randperm(starts.numel(), generator=gen)[:windows_per_epoch]
        starts = starts[pick.sort().values]
    return starts, W


def heldout_segments(split: int, n: int, segment: int | None) -> tuple[torch.Tensor, int, int]:
    """Segments covering the held-out samples k = split..n-1 once: (starts, length, first counted offset
    of the last segment). Segments have equal length ceil(n_hold / ceil(n_hold / segment)); the last one
    ends at n and overlaps the one before, its overlap (offsets < returned value) is not counted twice."""
    n_hold = n - split
    n_seg = 1 if segment is None else max(1, -(-n_hold // segment))
    length = -(-n_hold // n_seg)
    starts = [split + i * length for i in range(n_seg - 1)] + [n - length]
    skip_last = (split + (n_seg - 1) * length) - (n - length)
    return torch.tensor(starts), length, skip_last


def _windows(t: torch.Tensor, starts: torch.Tensor, lag: int, length: int) -> torch.Tensor:
    """Rows t[s - lag : s + length] for each start s: (B, lag + length, ...) from t (N, ...)."""
    idx = starts[:, None] + torch.arange(-lag, length)[None]
    return t[idx.to(t.device)]


def _diverged_message(phase: str, epoch: int, best_epoch: int) -> str:
    return (
        f"{phase} training loss diverged (non-finite or > {DIVERGENCE_LOSS:g}) in epoch {epoch}; "
        f"kept the best parameters (epoch {best_epoch})"
    )


class Trainer:
    """One fit: the network, its fitted-model wrapper, the data tensors, the history, the stopping rule and
    the clock. ``success`` false after a divergence; ``budget_hit`` true once the time budget stopped it."""

    def __init__(
        self,
        fitted: RBFFitted,
        data: Standardised,
        y: np.ndarray,
        U: np.ndarray,
        s: TrainingSettings,
        clock: Clock | None = None,
    ):
        self.fitted, self.net, self.s = fitted, fitted.net, s
        self.data, self.y, self.U = data, y, U
        self.L = fitted.max_lag
        self.gen = torch.Generator(device="cpu").manual_seed(s.seed)
        self.history = History(s.log_every)
        self.stopping = EarlyStopping(self.net, s.stopping.patience, s.stopping.min_improvement)
        self.clock = clock or Clock(time.perf_counter(), s.stopping.time_budget_s)
        self.success, self.message, self.stopped_early, self.budget_hit = True, "", False, False

    @property
    def _after_one_step(self) -> str:
        """What follows the one-step phase (for its ETA line): the free-run phase, if any."""
        n = self.s.free_run.epochs
        return f"up to {n} free-run epochs, timed once they start" if n > 0 else ""

    def _fail(self, phase: str) -> None:
        self.success = False
        self.message = _diverged_message(phase, self.history.epoch + 1, self.stopping.best_epoch)
        logger.warning("rbf: %s", self.message)

    def _out_of_time(self) -> bool:
        if self.clock.exhausted():
            self.budget_hit = self.stopped_early = True
            logger.info(
                "rbf: time budget of %.3g s reached after %.1f s (epoch %d); keeping the best parameters",
                self.s.stopping.time_budget_s,
                self.clock.elapsed(),
                self.history.epoch,
            )
        return self.budget_hit

    def one_step_phase(self) -> int:
        """Teacher-forced one-step MSE; returns the number of epochs run.

        The train loss of an epoch is the mean of its minibatch losses (each taken before its update)."""
        s, d, dev = self.s, self.data, self.s.device
        Zt, Tt = _tensor(d.Z, dev), _tensor(d.T, dev)
        Ztr, Ttr, Zho, Tho = Zt[: d.n_train], Tt[: d.n_train], Zt[d.n_train :], Tt[d.n_train :]
        opt = Adam(self.net.parameters(), lr=s.one_step.lr)
        n_tr, epochs = Ztr.shape[0], 0
        self.clock.start_phase()
        for _ in range(s.one_step.epochs):
            if self._out_of_time():
                break
            epochs += 1
            bad, tot = False, 0.0
            for idx in epoch_batches(n_tr, s.one_step.batch_size, s.one_step.max_batches, self.gen):
                idx = idx.to(dev)
                opt.zero_grad(set_to_none=True)
                loss = mse(self.net(Ztr[idx]), Ttr[idx])
                lv = float(loss.detach())
                if diverged(lv):
                    bad = True
                    break
                loss.backward()
                opt.step()
                tot += lv * idx.numel()
            if not bad:
                tr_loss = tot / n_tr
                with torch.no_grad():
                    ho_loss = float(mse(self.net(Zho), Tho)) if d.n_hold else tr_loss
                bad = not math.isfinite(ho_loss)
            if bad:
                self._fail("one-step")
                break
            self.history.record(0, tr_loss, ho_loss, self.clock, s.one_step.epochs, self._after_one_step)
            if self.stopping.update(ho_loss, self.history.epoch):
                self.stopped_early = True
                break
        if epochs == 0 and d.n_hold:  # stopped before the first epoch: the initial network, scored
            with torch.no_grad():
                self.stopping.restart(float(mse(self.net(Zho), Tho)))
        self.stopping.restore()
        return epochs

    def _heldout_free_run(self, Ut: torch.Tensor, ys_all: torch.Tensor) -> float:
        """Free-run MSE (standardised) on the held-out tail, in segments of ``heldout_window`` samples run as
        one batch, each started from the measured outputs before it; NaN without a held-out tail."""
        d, L = self.data, self.L
        if not d.n_hold:
            return math.nan
        starts, length, skip = heldout_segments(d.split, ys_all.shape[0], self.s.free_run.heldout_window)
        with torch.no_grad():
            Uw, Yw = _windows(Ut[0], starts, L, length), _windows(ys_all, starts, L, length)
            out = self.fitted.standardised_free_run(Uw, Yw[:, :L].flip(1)[:, : self.s.ylag], L, L + length)
            err = (out - Yw[:, L:]) ** 2
            total = err[:-1].sum() + err[-1, skip:].sum()
            return float(total) / d.n_hold

    def _window_epoch(self, opt: Adam, Ut: torch.Tensor, ys_all: torch.Tensor) -> float | None:
        """One epoch of truncated BPTT over random windows of the training part; mean loss, or None if it
        diverged."""
        s, d, L = self.s, self.data, self.L
        starts, W = window_starts(d.split, L, s.free_run.window, s.free_run.windows_per_epoch, self.gen)
        Uw, Yw = _windows(Ut[0], starts, L, W), _windows(ys_all, starts, L, W)  # (B, L+W, m), (B, L+W)
        hist_y = Yw[:, :L].flip(1)[:, : s.ylag]
        tot, cnt = 0.0, 0
        for a in range(L, L + W, s.free_run.tbptt):
            b = min(a + s.free_run.tbptt, L + W)
            opt.zero_grad(set_to_none=True)
            out = self.fitted.standardised_free_run(Uw, hist_y, a, b)
            loss = mse(out, Yw[:, a:b])
            lv = float(loss.detach())
            if diverged(lv):
                return None
            loss.backward()
            opt.step()
            tot += lv * (b - a)
            cnt += b - a
            with torch.no_grad():
                hist_y = torch.cat([out.detach().flip(1), hist_y], dim=1)[:, : s.ylag]
        return tot / max(cnt, 1)

    def free_run_phase(self) -> int:
        """Free-run MSE with truncated BPTT; returns the number of epochs run."""
        s, d = self.s, self.data
        Ut = _tensor(self.U, s.device)[None]  # (1, N, m)
        ys_all = _tensor((self.y - d.y_mean) / d.y_std, s.device)
        if d.n_hold:
            self.stopping.restart(self._heldout_free_run(Ut, ys_all))
        opt = Adam(self.net.parameters(), lr=s.free_run.lr)
        self.stopping.since = 0
        epochs = 0
        self.clock.start_phase()
        for _ in range(s.free_run.epochs):
            if self._out_of_time():
                break
            epochs += 1
            tr_loss = self._window_epoch(opt, Ut, ys_all)
            ho_loss = self._heldout_free_run(Ut, ys_all) if tr_loss is not None else math.nan
            if tr_loss is None or (d.n_hold and not math.isfinite(ho_loss)):
                self._fail("free-run")
                break
            self.history.record(1, tr_loss, ho_loss, self.clock, s.free_run.epochs)
            if self.stopping.update(ho_loss if d.n_hold else tr_loss, self.history.epoch):
                self.stopped_early = True
                break
        self.stopping.restore()
        return epochs


def train(
    y: np.ndarray,
    U: np.ndarray,
    *,
    input_names: Sequence[str],
    output_name: str,
    s: TrainingSettings,
    hyper: Mapping[str, Any],
    name: str,
    t0: float,
) -> RBFFitted:
    """Fit an RBF-NARX model to output ``y`` (N,) and inputs ``U`` (N, m); the report goes to ``training_``.

    ``t0`` (``time.perf_counter``) starts the clock of ``s.stopping.time_budget_s`` and of ``fit_time_s``.
    The steps are helpers: ``standardise``, ``initial_network``, the two training phases of :class:`Trainer`,
    :func:`training_report`."""
    clock = Clock(t0, s.stopping.time_budget_s)
    data = standardise(y, U, s)
    net = initial_network(data.Z[: data.n_train], data.T[: data.n_train], s)
    fitted = RBFFitted(
        input_names=input_names,
        output_name=output_name,
        ylag=s.ylag,
        xlag=s.xlag,
        net=net,
        x_mean=data.x_mean,
        x_std=data.x_std,
        y_mean=data.y_mean,
        y_std=data.y_std,
        y_range=(float(y.min()), float(y.max())),
        hyper=hyper,
        device=s.device,
        name=name,
    )
    logger.info(
        "rbf: %d training and %d held-out samples, %d regressors, %d centres; initialised in %.2f s",
        data.split,
        data.n_hold,
        data.Z.shape[1],
        s.network.n_centers,
        clock.elapsed(),
    )
    trainer = Trainer(fitted, data, y, U, s, clock)
    ep1 = trainer.one_step_phase()
    run2 = trainer.success and s.free_run.epochs > 0 and not trainer.budget_hit
    ep2 = trainer.free_run_phase() if run2 else 0
    fitted.loss_history_ = trainer.history.arrays()
    fitted.training_ = training_report(trainer, ep1, ep2, clock.elapsed(), s)
    logger.info("rbf: %s (%.2f s)", fitted.training_.message, fitted.training_.fit_time_s)
    return fitted


def training_report(trainer: Trainer, ep1: int, ep2: int, fit_time: float, s: TrainingSettings) -> TrainingReport:
    """The fit's :class:`~workbench.core.results.TrainingReport`: epochs of each phase, the best held-out loss and
    its epoch, the time budget's stop, ``fit_time`` (s), threads and device."""
    st = trainer.stopping
    message = trainer.message
    if trainer.success:
        message = (
            f"trained {ep1} one-step + {ep2} free-run epochs; best held-out loss {st.best:.6g} at epoch {st.best_epoch}"
        )
        if trainer.budget_hit:
            message = (
                f"stopped on the time budget (time_budget_s={s.stopping.time_budget_s:g}) after {fit_time:.1f} s: "
                + message
            )
    return TrainingReport(
        success=trainer.success,
        message=message,
        epochs_one_step=ep1,
        epochs_free_run=ep2,
        best_epoch=int(st.best_epoch),
        best_heldout=float(st.best),
        stopped_early=trainer.stopped_early,
        fit_time_s=float(fit_time),
        threads=int(torch.get_num_threads()),
        device=str(s.device),
    )
