"""Training of the neural state-space model on the simulation error (Beintema, Schoukens & Tóth 2021).

1. standardise inputs and output on the training part of the record (a held-out tail of ``validation_fraction``
   is kept for early stopping); with ``average_period`` the training part's whole periods are first averaged into
   one period, extended circularly so that subsections start at every phase (:func:`periodic_mean`);
2. linear part: an output-error model of each order in ``orders`` (:mod:`workbench.neural.linear`), the best on
   the held-out tail, realised in the basis where its simulated states are white (unit covariance); residual
   networks f, h zero;
3. encoder: its linear map by least squares from the past windows to the linear model's states, residual zero;
4. Adam on the truncated simulation error: per batch, ``batch_size`` subsections of ``horizon`` samples drawn
   across the training part, each started from the encoder's state; gradient-norm clipping, a short linear
   warm-up, then cosine decay of the learning rate over all ``epochs × batches_per_epoch`` steps;
5. after every epoch, the full free run of the held-out tail (started by the encoder from its first samples):
   the best parameters are kept and training stops after ``patience`` epochs without improvement, at the
   wall-clock or CPU-time budget, or when the loss diverges (best parameters kept, ``success`` False).
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from workbench.core.progress import Progress
from workbench.core.results import TrainingReport
from workbench.neural.fitted import NeuralSSFitted, Standardisation
from workbench.neural.linear import LinearModel, burn_in, choose_order, simulated_states, whitened
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet
from workbench.rbf.adam import Adam

logger = logging.getLogger("workbench.neural")

#: standardised MSE above which a training loss counts as diverged
DIVERGENCE_LOSS = 1e6
#: ridge of the encoder's least-squares initialisation, relative to the rows' count (the rows are standardised):
#: the past windows of a smooth record are nearly collinear (15 + 15 lags of the oscillator: weights up to 1e4
#: without it, 21 with it, the same held-out free-run error)
ENCODER_RIDGE = 1e-6
#: most steps of learning-rate warm-up (:func:`warmup_steps`)
MAX_WARMUP = 200


@dataclass(frozen=True)
class TrainingSettings:
    """Validated settings of one fit (their meaning: ``workbench.pipelines.neural_ss.NeuralSSPipeline``)."""

    orders: tuple[int, ...]
    oe_max_nfev: int
    hidden: int
    na: int
    nb: int
    encoder_hidden: int
    activation_f: str
    activation_h: str
    horizon: int
    batch_size: int
    batches_per_epoch: int
    epochs: int
    lr: float
    lr_final: float
    clip: float
    patience: int
    validation_fraction: float
    time_budget_s: float | None
    seed: int
    device: torch.device
    cpu_budget_s: float | None = None
    average_period: int = 0


@dataclass(frozen=True)
class Record:
    """The standardised record as tensors: ỹ (N,), ũ (N, n_u); samples < ``split`` train, the rest held out."""

    y: torch.Tensor
    u: torch.Tensor
    split: int
    scaler: Standardisation


def prepare(y: np.ndarray, U: np.ndarray, s: TrainingSettings) -> Record:
    """Split off the held-out tail and standardise on the rest (averaged over its periods with
    ``s.average_period``: :func:`periodic_mean`); ValueError when a part is too short."""
    N, L = y.shape[0], max(s.na, s.nb)
    n_hold = int(round(s.validation_fraction * N))
    split = N - n_hold if n_hold > L + 1 else N
    if s.average_period:
        yp, Up = periodic_mean(y[:split], U[:split], s.average_period, L, s.horizon)
        y, U, split = np.concatenate([yp, y[split:]]), np.concatenate([Up, U[split:]]), yp.shape[0]
    if split - L - s.horizon < 1:
        raise ValueError(
            f"{N} samples (held-out tail {N - split}) leave no training subsection of horizon {s.horizon} "
            f"after the encoder window {L}; lower horizon or validation_fraction"
        )
    sc = Standardisation.fit(y[:split], U[:split])
    yt, ut = sc.outputs(y), sc.inputs(U)
    dev = s.device
    return Record(torch.as_tensor(yt, dtype=DTYPE, device=dev), torch.as_tensor(ut, dtype=DTYPE, device=dev), split, sc)


def periodic_mean(
    y: np.ndarray, U: np.ndarray, period: int, window: int, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """The mean period of a periodic record in steady state, extended circularly.

    Parameters
    ----------
    y : numpy.ndarray
        (N,) outputs, model units.
    U : numpy.ndarray
        (N, n_u) inputs, model units.
    period : int
        Samples per period P; the first ⌊N / P⌋ whole periods are averaged (the rest dropped).
    window, horizon : int
        Encoder window L and subsection length T.

    Returns
    -------
    tuple of numpy.ndarray
        (y (L + P + T − 1,), U (L + P + T − 1, n_u)): the mean period m with its last L samples before it and its
        first T − 1 after it, so that the P subsections starting at L .. L + P − 1 (after their window) cover
        every phase once. ValueError when N < P or P ≤ L.
    """
    n = y.shape[0] // period
    if n < 1 or period <= window:
        raise ValueError(
            f"average_period={period}: the training part of {y.shape[0]} samples needs at least one whole period "
            f"longer than the encoder window {window}"
        )
    ym = y[: n * period].reshape(n, period).mean(axis=0)
    Um = U[: n * period].reshape(n, period, U.shape[1]).mean(axis=0)
    idx = np.arange(-window, period + horizon - 1) % period
    return ym[idx], Um[idx]


def initial_model(rec: Record, s: TrainingSettings) -> tuple[StateSpaceNet, Encoder, LinearModel, list[LinearModel]]:
    """The network with its linear part from the best OE model, the encoder fitted to that model's states."""
    y, u = rec.y.cpu().numpy(), rec.u.cpu().numpy()
    best, cands = choose_order(y, u, rec.split, s.orders, s.oe_max_nfev)
    ss = best.state_space()
    x_lin = simulated_states(ss[0], ss[1], ss[4], u[: rec.split])
    ss, x_lin = whitened(ss, x_lin, burn_in(rec.split))
    A, B, C, D, bx = (torch.as_tensor(a) for a in ss)
    net = StateSpaceNet(A, B, C, D, s.hidden, bx=bx, activation_f=s.activation_f, activation_h=s.activation_h)
    enc = Encoder(s.na, s.nb, u.shape[1], best.order, s.encoder_hidden)
    fit_encoder_linear(enc, y[: rec.split], u[: rec.split], x_lin)
    return net.to(s.device), enc.to(s.device), best, cands


def fit_encoder_linear(enc: Encoder, y: np.ndarray, u: np.ndarray, x: np.ndarray, ridge: float = ENCODER_RIDGE) -> None:
    """The encoder's linear map by ridge least squares of the states x (N, n_x) on the past windows of
    ỹ (N,) and ũ (N, n_u) (rows k ≥ max(window, burn_in(N)): x is a free run from rest)."""
    L, N = enc.window, y.shape[0]
    k0 = max(L, burn_in(N))
    idx = np.arange(k0, N)[:, None] + np.arange(-L, 0)[None, :]
    with torch.no_grad():
        Z = enc.rows(torch.as_tensor(y[idx]), torch.as_tensor(u[idx])).numpy()
    Z1 = np.column_stack([Z, np.ones(Z.shape[0])])
    G = Z1.T @ Z1 + ridge * Z.shape[0] * np.eye(Z1.shape[1])
    W = np.linalg.solve(G, Z1.T @ x[k0:])
    with torch.no_grad():
        enc.linear.weight.copy_(torch.as_tensor(W[:-1].T))
        enc.linear.bias.copy_(torch.as_tensor(W[-1]))


def subsections(rec: Record, starts: torch.Tensor, window: int, horizon: int) -> tuple[torch.Tensor, ...]:
    """(ỹ past (B, window), ũ past (B, window, n_u), ũ (B, horizon, n_u), ỹ target (B, horizon)) of the
    subsections starting at ``starts`` (B,)."""
    idx = starts.to(rec.y.device)[:, None] + torch.arange(-window, horizon, device=rec.y.device)[None, :]
    yw, uw = rec.y[idx], rec.u[idx]
    return yw[:, :window], uw[:, :window], uw[:, window:], yw[:, window:]


def simulation_loss(net: StateSpaceNet, enc: Encoder, parts: Sequence[torch.Tensor]) -> torch.Tensor:
    """Mean squared simulation error over the subsections ``parts`` (:func:`subsections`), standardised units."""
    y_past, u_past, u, target = parts
    y_hat, _ = net.rollout(enc(y_past, u_past), u)
    return torch.mean((y_hat - target) ** 2)


def free_run_mse(net: StateSpaceNet, enc: Encoder, y: torch.Tensor, u: torch.Tensor) -> float:
    """Full free-run MSE of a record ỹ (N,), ũ (N, n_u) started by the encoder from its first window samples."""
    L = enc.window
    with torch.no_grad():
        y_hat, _ = net.rollout(enc(y[None, :L], u[None, :L]), u[None, L:])
    e = float(torch.mean((y_hat[0] - y[L:]) ** 2))
    return e if math.isfinite(e) else math.inf


class Stopper:
    """The best parameters of both modules by held-out loss; ``update`` True after ``patience`` epochs without
    a lower one."""

    def __init__(self, modules: Mapping[str, torch.nn.Module], patience: int) -> None:
        self.modules, self.patience = modules, patience
        self.best, self.best_epoch, self.since = math.inf, 0, 0
        self.state = self._snapshot()

    def _snapshot(self) -> dict[str, Any]:
        return {k: copy.deepcopy(m.state_dict()) for k, m in self.modules.items()}

    def update(self, loss: float, epoch: int) -> bool:
        """Record the held-out ``loss`` of ``epoch`` (keeping the parameters when it is the lowest so far);
        True when ``patience`` epochs have passed without a lower one."""
        if loss < self.best:
            self.best, self.best_epoch, self.since = loss, epoch, 0
            self.state = self._snapshot()
        else:
            self.since += 1
        return self.since >= self.patience

    def restore(self) -> None:
        """Load the best parameters kept into both modules."""
        for k, m in self.modules.items():
            m.load_state_dict(self.state[k])


def cosine_lr(step: int, total: int, lr: float, lr_final: float) -> float:
    """Linear warm-up over the first :func:`warmup_steps` steps, then cosine decay from ``lr`` to ``lr_final`` at
    step ``total``. Adam's first steps move every parameter by about the learning rate whatever its gradient;
    the warm-up keeps them from throwing the linear part's poles out of the unit disc."""
    w = warmup_steps(total)
    if step < w:
        return lr * (step + 1) / (w + 1)
    return lr_final + 0.5 * (lr - lr_final) * (1.0 + math.cos(math.pi * min(step, total) / max(total, 1)))


def warmup_steps(total: int) -> int:
    """Steps of linear warm-up: 5 % of all, at most :data:`MAX_WARMUP`."""
    return min(MAX_WARMUP, total // 20)


def run_epoch(net: StateSpaceNet, enc: Encoder, rec: Record, opt: Adam, s: TrainingSettings, state: dict) -> float:
    """One epoch of ``batches_per_epoch`` Adam steps on random subsections; the mean training loss (inf when it
    diverged). ``state``: the step counter and the torch generator."""
    L, params = max(s.na, s.nb), [p for m in (net, enc) for p in m.parameters()]
    total, losses = s.epochs * s.batches_per_epoch, []
    for _ in range(s.batches_per_epoch):
        starts = torch.randint(L, rec.split - s.horizon + 1, (s.batch_size,), generator=state["gen"])
        loss = simulation_loss(net, enc, subsections(rec, starts, L, s.horizon))
        value = float(loss.detach())
        if not math.isfinite(value) or value > DIVERGENCE_LOSS:
            return math.inf
        opt.lr = cosine_lr(state["step"], total, s.lr, s.lr_final)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, s.clip)
        opt.step()
        state["step"] += 1
        losses.append(value)
    return float(np.mean(losses))


def over_budget(s: TrainingSettings, t0: float, c0: float, epochs: int = 1) -> str:
    """Which budget the next epoch would pass ("" when none): the wall clock since ``t0``
    (``time.perf_counter``) against ``s.time_budget_s``, the process's CPU time since ``c0`` (``time.process_time``)
    against ``s.cpu_budget_s``, each spent time plus the mean of the ``epochs`` epochs run so far (so a fit stays
    within its budget; the first epoch always runs)."""
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = max(int(epochs), 1)
    if s.time_budget_s is not None and wall + wall / n > s.time_budget_s:
        return f"time budget {s.time_budget_s:g} s (another epoch of ~{wall / n:.3g} s would pass it)"
    if s.cpu_budget_s is not None and cpu + cpu / n > s.cpu_budget_s:
        return f"CPU-time budget {s.cpu_budget_s:g} s (another epoch of ~{cpu / n:.3g} s would pass it)"
    return ""


def y_range(rec: Record, y: np.ndarray, averaged: bool) -> tuple[float, float]:
    """(min, max) of the training part's output in model units: of y (N,), or of the record's mean period when
    ``averaged`` (:func:`periodic_mean`)."""
    part = rec.scaler.output_values(rec.y[: rec.split].cpu().numpy()) if averaged else y[: rec.split]
    return float(np.min(part)), float(np.max(part))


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
) -> NeuralSSFitted:
    """Fit the model on y (N,), U (N, n_u) (model units) as the module docstring describes (the epochs:
    :func:`epochs_until_stop`)."""
    c0 = time.process_time()
    rec = prepare(y, U, s)
    net, enc, lin, cands = initial_model(rec, s)
    hold = (rec.y[rec.split :], rec.u[rec.split :]) if rec.split < len(rec.y) else (rec.y, rec.u)
    stop = Stopper({"net": net, "encoder": enc}, s.patience)
    stop.update(free_run_mse(net, enc, *hold), 0)
    linear_heldout = stop.best
    hist, success, message, early = epochs_until_stop(net, enc, rec, hold, stop, s, (t0, c0))
    report = TrainingReport(
        success=success,
        message=message or f"{s.epochs} epochs",
        epochs_one_step=0,
        epochs_free_run=len(hist["epoch"]),
        best_epoch=stop.best_epoch,
        best_heldout=stop.best,
        stopped_early=early,
        fit_time_s=time.perf_counter() - t0,
        threads=torch.get_num_threads(),
        device=str(s.device),
        cpu_time_s=time.process_time() - c0,
    )
    linear = {
        "order": lin.order,
        "heldout_mse": linear_heldout,
        "candidates": {str(c.order): c.rmse for c in cands},
    }
    return NeuralSSFitted(
        net=net,
        encoder=enc,
        scaler=rec.scaler,
        input_names=input_names,
        output_name=output_name,
        y_range=y_range(rec, y, s.average_period > 0),
        hyper=hyper,
        name=name,
        linear=linear,
        loss_history={k: np.asarray(v) for k, v in hist.items()},
        training=report,
    )


def epochs_until_stop(
    net: StateSpaceNet,
    enc: Encoder,
    rec: Record,
    hold: tuple[torch.Tensor, torch.Tensor],
    stop: Stopper,
    s: TrainingSettings,
    clocks: tuple[float, float],
) -> tuple[dict[str, list[float]], bool, str, bool]:
    """Adam epochs (:func:`run_epoch`) with the held-out free run ``hold`` = (ỹ, ũ) scored after each, until
    ``s.epochs``, ``patience`` epochs without improvement, the budgets from ``clocks`` = (wall ``perf_counter``,
    CPU ``process_time`` at the start), or a diverging loss; the best parameters restored. Returns (the
    history: epoch, train and held-out losses; success; the stop's message, "" after all epochs; stopped early)."""
    opt = Adam([*net.parameters(), *enc.parameters()], lr=s.lr)
    state = {"step": 0, "gen": torch.Generator().manual_seed(s.seed)}
    hist: dict[str, list[float]] = {"epoch": [], "train": [], "heldout": []}
    progress = Progress("neural_ss training", s.epochs, logger, unit="epochs")
    success, message, early = True, "", False
    for epoch in range(1, s.epochs + 1):
        tr = run_epoch(net, enc, rec, opt, s, state)
        if not math.isfinite(tr):
            success, message = False, f"training loss diverged in epoch {epoch}; best parameters kept"
            break
        ho = free_run_mse(net, enc, *hold)
        for k, v in zip(hist, (epoch, tr, ho)):
            hist[k].append(v)
        done = stop.update(ho, epoch)
        progress.advance(1, f"train {tr:.4g}, held-out free run {ho:.4g} (best {stop.best:.4g})")
        if done:
            early, message = True, f"early stop after epoch {epoch}: {s.patience} epochs without improvement"
            break
        budget = over_budget(s, *clocks, epoch)
        if budget:
            early, message = True, f"{budget}: stopped after epoch {epoch}"
            break
    stop.restore()
    progress.finish(message)
    return hist, success, message, early
