"""Training of the RBF-NARX network (docs/design.md, "RBF baseline").

1. standardise the regressors and the target on the training part of the record (a held-out tail of
   ``validation_fraction`` is kept for early stopping);
2. initialise: k-means centres, constant widths, ridge least-squares output layer;
3. phase 1: Adam on the teacher-forced one-step MSE (minibatches);
4. phase 2 (optional): Adam on the free-run (simulation) MSE over windows of the record with truncated
   back-propagation through time.

Both phases share one early-stopping rule (:class:`EarlyStopping`: keep the best parameters, stop after
``patience`` epochs without improvement) and one divergence rule (:func:`diverged`); a diverging loss
stops training with the best parameters kept and ``success=False`` in the report.
"""
from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from workbench.core.results import TrainingReport
from workbench.rbf.fitted import RBFFitted
from workbench.rbf.kmeans import kmeans
from workbench.rbf.network import DTYPE, RBFNet, lagged_regressors

logger = logging.getLogger("workbench.rbf")

#: standardised MSE above which a training loss counts as diverged
DIVERGENCE_LOSS = 1e6


@dataclass(frozen=True)
class TrainingSettings:
    """Validated hyper-parameters of one fit (see ``workbench.pipelines.rbf.RBFPipeline`` for their meaning)."""

    ylag: int
    xlag: int
    n_centers: int
    epochs: int
    free_run_epochs: int
    batch_size: int
    window: int
    tbptt: int
    patience: int
    log_every: int
    seed: int
    lr: float
    free_run_lr: float
    width_init: float
    ridge: float
    validation_fraction: float
    linear: bool
    device: torch.device


def mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error (module-level so tests can inject a failing loss)."""
    return torch.mean((pred - target) ** 2)


def diverged(loss: float) -> bool:
    """A training loss that is non-finite or above :data:`DIVERGENCE_LOSS`."""
    return not math.isfinite(loss) or loss > DIVERGENCE_LOSS


class History:
    """Loss per epoch over both phases: epoch number, phase (0 one-step, 1 free run), train and held-out loss."""

    def __init__(self, log_every: int) -> None:
        self.log_every = log_every
        self.rows: dict[str, list[float]] = {"epoch": [], "phase": [], "train": [], "heldout": []}

    @property
    def epoch(self) -> int:
        return len(self.rows["epoch"])

    def record(self, phase: int, train: float, heldout: float) -> None:
        e = self.epoch + 1
        for key, v in zip(self.rows, (e, phase, train, heldout)):
            self.rows[key].append(v)
        if self.log_every and e % self.log_every == 0:
            logger.info("rbf epoch %d (%s): train loss %.6g, held-out loss %.6g", e,
                        "one-step" if phase == 0 else "free-run", train, heldout)

    def arrays(self) -> dict[str, np.ndarray]:
        r = self.rows
        return {"epoch": np.asarray(r["epoch"], dtype=int), "phase": np.asarray(r["phase"], dtype=int),
                "train": np.asarray(r["train"], dtype=float), "heldout": np.asarray(r["heldout"], dtype=float)}


@dataclass
class EarlyStopping:
    """Keeps the parameters of the lowest loss seen; ``exhausted`` after ``patience`` epochs without a new best."""

    net: RBFNet
    patience: int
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

    def update(self, loss: float, epoch: int) -> bool:
        """Record the loss of ``epoch``; True once ``patience`` epochs brought no improvement."""
        if loss < self.best:
            self.best, self.best_epoch, self.since = loss, epoch, 0
            self.best_state = copy.deepcopy(self.net.state_dict())
            return False
        self.since += 1
        return self.since >= self.patience

    def restore(self) -> None:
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


def standardise(y: np.ndarray, U: np.ndarray, s: TrainingSettings) -> Standardised:
    """Split off the held-out tail and standardise; ValueError when no training window remains."""
    L, N = max(s.ylag, s.xlag), y.shape[0]
    n_hold = int(round(s.validation_fraction * N))
    split = N - n_hold  # rows k < split train, k >= split held out
    if split - L < 1:
        raise ValueError(f"empty training window: {N} samples, max lag {L}, held-out tail {n_hold} "
                         f"(validation_fraction={s.validation_fraction}) leave no training sample")
    if 0 < n_hold < 2:
        n_hold, split = 0, N
    X = lagged_regressors(y, U, s.ylag, s.xlag)  # rows k = L..N-1
    T = y[L:]
    Xtr, Ttr = X[: split - L], T[: split - L]
    if Xtr.shape[0] < s.n_centers:
        raise ValueError(f"n_centers={s.n_centers} exceeds the {Xtr.shape[0]} training regressors")
    x_mean, x_std = Xtr.mean(axis=0), Xtr.std(axis=0)
    x_std = np.where(x_std > 0, x_std, 1.0)  # constant column: unit scale
    y_mean, y_std = float(Ttr.mean()), float(Ttr.std())
    y_std = y_std if y_std > 0 else 1.0
    return Standardised((X - x_mean) / x_std, (T - y_mean) / y_std, split - L, split, n_hold,
                        x_mean, x_std, y_mean, y_std)


def _tensor(a: Any, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(np.array(a, dtype=float, copy=True), dtype=DTYPE, device=device)


def initial_network(Z: np.ndarray, T: np.ndarray, s: TrainingSettings) -> RBFNet:
    """k-means++ centres on ``Z`` (n, D), widths ``width_init``, output layer by ridge least squares."""
    C0 = kmeans(Z, s.n_centers, seed=s.seed)
    lw0 = np.full_like(C0, math.log(s.width_init))
    Phi = np.exp(-np.sum(((Z[:, None, :] - C0[None]) / s.width_init) ** 2, axis=2))
    C = s.n_centers
    A = np.column_stack([Phi] + ([Z] if s.linear else []) + [np.ones(Phi.shape[0])])
    reg = s.ridge * max(1.0, float(np.trace(A.T @ A)) / A.shape[1]) * np.eye(A.shape[1])
    reg[-1, -1] = 0.0
    sol = np.linalg.solve(A.T @ A + reg, A.T @ T)
    dev = s.device
    return RBFNet(_tensor(C0, dev), _tensor(lw0, dev), _tensor(sol[:C], dev), _tensor(sol[-1], dev),
                  _tensor(sol[C:-1], dev) if s.linear else None)


def _diverged_message(phase: str, epoch: int, best_epoch: int) -> str:
    return (f"{phase} training loss diverged (non-finite or > {DIVERGENCE_LOSS:g}) in epoch {epoch}; "
            f"kept the best parameters (epoch {best_epoch})")


class Trainer:
    """One fit: the network, its fitted-model wrapper, the data tensors, the history and the stopping rule."""

    def __init__(self, fitted: RBFFitted, data: Standardised, y: np.ndarray, U: np.ndarray, s: TrainingSettings):
        self.fitted, self.net, self.s = fitted, fitted.net, s
        self.data, self.y, self.U = data, y, U
        self.gen = torch.Generator(device="cpu").manual_seed(s.seed)
        self.history = History(s.log_every)
        self.stopping = EarlyStopping(self.net, s.patience)
        self.success, self.message, self.stopped_early = True, "", False

    def _fail(self, phase: str) -> None:
        self.success = False
        self.message = _diverged_message(phase, self.history.epoch + 1, self.stopping.best_epoch)
        logger.warning("rbf: %s", self.message)

    def one_step_phase(self) -> int:
        """Teacher-forced one-step MSE; returns the number of epochs run."""
        s, d, dev = self.s, self.data, self.s.device
        Zt, Tt = _tensor(d.Z, dev), _tensor(d.T, dev)
        Ztr, Ttr, Zho, Tho = Zt[: d.n_train], Tt[: d.n_train], Zt[d.n_train:], Tt[d.n_train:]
        opt = torch.optim.Adam(self.net.parameters(), lr=s.lr)
        n_tr, epochs = Ztr.shape[0], 0
        for _ in range(s.epochs):
            epochs += 1
            perm = torch.randperm(n_tr, generator=self.gen).to(dev)
            bad = False
            for start in range(0, n_tr, s.batch_size):
                idx = perm[start:start + s.batch_size]
                opt.zero_grad(set_to_none=True)
                loss = mse(self.net(Ztr[idx]), Ttr[idx])
                if diverged(float(loss.detach())):
                    bad = True
                    break
                loss.backward()
                opt.step()
            if not bad:
                with torch.no_grad():
                    tr_loss = float(mse(self.net(Ztr), Ttr))
                    ho_loss = float(mse(self.net(Zho), Tho)) if d.n_hold else tr_loss
                bad = diverged(tr_loss) or not math.isfinite(ho_loss)
            if bad:
                self._fail("one-step")
                break
            self.history.record(0, tr_loss, ho_loss)
            if self.stopping.update(ho_loss, self.history.epoch):
                self.stopped_early = True
                break
        self.stopping.restore()
        return epochs

    def _heldout_free_run(self, Ut: torch.Tensor, ys_all: torch.Tensor) -> float:
        d = self.data
        if not d.n_hold:
            return math.nan
        with torch.no_grad():
            part = self.fitted._input_part(Ut)
            h0 = ys_all[d.split - self.s.ylag:d.split].flip(0)[None]
            out = self.fitted._run(part, h0, d.split, ys_all.shape[0])
            return float(mse(out[0], ys_all[d.split:]))

    def _window_epoch(self, opt: torch.optim.Optimizer, Ut: torch.Tensor, ys_all: torch.Tensor) -> float | None:
        """One pass of truncated BPTT over windows tiling the training part; mean loss, or None if it diverged."""
        s, d, dev = self.s, self.data, self.s.device
        L = max(s.ylag, s.xlag)
        W = min(s.window, d.split - L)
        off = int(torch.randint(0, W, (1,), generator=self.gen)) if d.split - L > W else 0
        starts = torch.as_tensor(list(range(L + off, d.split - W + 1, W)) or [L], device=dev)
        idx = starts[:, None] + torch.arange(-L, W, device=dev)[None]  # windows with their lag history
        Uw, Yw = Ut[0][idx], ys_all[idx]  # (B, L+W, m), (B, L+W)
        hist_y = Yw[:, :L].flip(1)[:, :s.ylag]
        tot, cnt = 0.0, 0
        for a in range(L, L + W, s.tbptt):
            b = min(a + s.tbptt, L + W)
            opt.zero_grad(set_to_none=True)
            out = self.fitted._run(self.fitted._input_part(Uw), hist_y, a, b)
            loss = mse(out, Yw[:, a:b])
            lv = float(loss.detach())
            if diverged(lv):
                return None
            loss.backward()
            opt.step()
            tot += lv * (b - a)
            cnt += b - a
            with torch.no_grad():
                hist_y = torch.cat([out.detach().flip(1), hist_y], dim=1)[:, :s.ylag]
        return tot / max(cnt, 1)

    def free_run_phase(self) -> int:
        """Free-run MSE with truncated BPTT; returns the number of epochs run."""
        s, d = self.s, self.data
        Ut = _tensor(self.U, s.device)[None]  # (1, N, m)
        ys_all = _tensor((self.y - d.y_mean) / d.y_std, s.device)
        if d.n_hold:
            self.stopping.restart(self._heldout_free_run(Ut, ys_all))
        opt = torch.optim.Adam(self.net.parameters(), lr=s.free_run_lr)
        self.stopping.since = 0
        epochs = 0
        for _ in range(s.free_run_epochs):
            epochs += 1
            tr_loss = self._window_epoch(opt, Ut, ys_all)
            ho_loss = self._heldout_free_run(Ut, ys_all) if tr_loss is not None else math.nan
            if tr_loss is None or (d.n_hold and not math.isfinite(ho_loss)):
                self._fail("free-run")
                break
            self.history.record(1, tr_loss, ho_loss)
            if self.stopping.update(ho_loss if d.n_hold else tr_loss, self.history.epoch):
                self.stopped_early = True
                break
        self.stopping.restore()
        return epochs


def train(y: np.ndarray, U: np.ndarray, *, input_names: Sequence[str], output_name: str, s: TrainingSettings,
          hyper: Mapping[str, Any], name: str, t0: float) -> RBFFitted:
    """Fit an RBF-NARX model to output ``y`` (N,) and inputs ``U`` (N, m); the report goes to ``training_``."""
    data = standardise(y, U, s)
    net = initial_network(data.Z[: data.n_train], data.T[: data.n_train], s)
    fitted = RBFFitted(input_names=input_names, output_name=output_name, ylag=s.ylag, xlag=s.xlag, net=net,
                       x_mean=data.x_mean, x_std=data.x_std, y_mean=data.y_mean, y_std=data.y_std,
                       y_range=(float(y.min()), float(y.max())), hyper=hyper, device=s.device, name=name)
    trainer = Trainer(fitted, data, y, U, s)
    ep1 = trainer.one_step_phase()
    ep2 = trainer.free_run_phase() if trainer.success and s.free_run_epochs > 0 else 0
    fit_time = time.perf_counter() - t0
    st = trainer.stopping
    message = trainer.message
    if trainer.success:
        message = (f"trained {ep1} one-step + {ep2} free-run epochs; best held-out loss "
                   f"{st.best:.6g} at epoch {st.best_epoch}")
    logger.info("rbf: %s (%.2f s)", message, fit_time)
    fitted.loss_history_ = trainer.history.arrays()
    fitted.training_ = TrainingReport(success=trainer.success, message=message, epochs_one_step=ep1,
                                      epochs_free_run=ep2, best_epoch=int(st.best_epoch),
                                      best_heldout=float(st.best), stopped_early=trainer.stopped_early,
                                      fit_time_s=float(fit_time), threads=int(torch.get_num_threads()),
                                      device=str(s.device))
    return fitted
