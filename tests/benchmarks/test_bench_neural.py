"""Benchmark of the neural state-space baseline's training: one epoch against the same epoch in plain torch.

Data: a standardised second-order record of 4000 samples (one input), the network of
``workbench.neural.network`` at the oscillator's size (3 states, 16 tanh units in f and in h, an encoder
from the past 10 outputs and inputs with 16 units), subsections of T = 50 in batches of 32, 10 batches an
epoch (truncated simulation, ``workbench.neural.training.run_epoch``: Adam, gradient clipping, cosine
learning rate).

- ``test_bench_neural_epoch``: ``run_epoch`` of the workbench; reference: the same epoch written by hand on
  plain tensors of the same shapes -- the encoder as two matrix products, the rollout as T unfused steps
  (``cat``, two matrix products, ``tanh``: the model's reference form ``StateSpaceNet.step``), the mean
  squared error, autograd, ``clip_grad_norm_`` and ``torch.optim.Adam``. Both do the same number of Adam
  steps on the same batches; ``ratio_to_torch_epoch`` is the gated ratio (the workbench's rollout computes the
  input parts of all T steps at once and stacks f and h into one product per step, so it is below 1).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from benchtools import Ref

# -- workbench names used here (public API of the neural package; update here when modules move) ----------
from workbench.neural.fitted import Standardisation
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet
from workbench.neural.training import Record, TrainingSettings, run_epoch, simulation_loss, subsections
from workbench.rbf.adam import Adam

N, NX, HIDDEN, NA, NB, ENC_HIDDEN = 4000, 3, 16, 10, 10, 16
HORIZON, BATCH, BATCHES = 50, 32, 10


def _record() -> Record:
    """A standardised record of a lightly damped second-order system with a cubic spring, driven by noise."""
    rng = np.random.default_rng(0)
    u = np.convolve(rng.standard_normal(N + 9), np.ones(10) / 10, mode="valid")
    y, v = np.zeros(N), 0.0
    for k in range(1, N):
        v = 0.97 * v - 0.02 * y[k - 1] - 0.01 * y[k - 1] ** 3 + 0.05 * u[k - 1]
        y[k] = y[k - 1] + v
    sc = Standardisation.fit(y, u[:, None])
    yt, ut = sc.outputs(y), sc.inputs(u[:, None])
    return Record(torch.as_tensor(yt, dtype=DTYPE), torch.as_tensor(ut, dtype=DTYPE), N - 800, sc)


def _settings() -> TrainingSettings:
    return TrainingSettings(
        orders=(NX,),
        oe_max_nfev=10,
        hidden=HIDDEN,
        na=NA,
        nb=NB,
        encoder_hidden=ENC_HIDDEN,
        activation_f="tanh",
        activation_h="tanh",
        horizon=HORIZON,
        batch_size=BATCH,
        batches_per_epoch=BATCHES,
        epochs=100,
        lr=1e-3,
        lr_final=1e-5,
        clip=1.0,
        patience=100,
        validation_fraction=0.2,
        time_budget_s=None,
        seed=0,
        device=torch.device("cpu"),
    )


def _model(seed: int = 0) -> tuple[StateSpaceNet, Encoder]:
    """A stable linear part (A 0.9·I with a small rotation), random hidden layers and non-zero output layers."""
    torch.manual_seed(seed)
    A = 0.9 * torch.eye(NX, dtype=DTYPE) + 0.05 * torch.randn(NX, NX, dtype=DTYPE)
    net = StateSpaceNet(
        A, 0.1 * torch.randn(NX, 1, dtype=DTYPE), torch.randn(1, NX, dtype=DTYPE), torch.zeros(1, 1), HIDDEN
    )
    enc = Encoder(NA, NB, 1, NX, ENC_HIDDEN)
    with torch.no_grad():
        for p in (*net.parameters(), *enc.parameters()):
            if p.abs().sum() == 0:  # the zero-initialised output layers and the encoder's linear map
                p.copy_(0.01 * torch.randn_like(p))
    return net, enc


def _workbench_epoch(rec: Record, s: TrainingSettings) -> float:
    net, enc = _model()
    opt = Adam([*net.parameters(), *enc.parameters()], lr=s.lr)
    state = {"step": 0, "gen": torch.Generator().manual_seed(0)}
    return run_epoch(net, enc, rec, opt, s, state)


def _plain_params(net: StateSpaceNet, enc: Encoder) -> dict[str, torch.Tensor]:
    named = {f"net.{k}": v for k, v in net.named_parameters()} | {f"enc.{k}": v for k, v in enc.named_parameters()}
    return {k: v.detach().clone().requires_grad_(True) for k, v in named.items()}


def _plain_loss(p: dict[str, torch.Tensor], y_past, u_past, u, target) -> torch.Tensor:
    """The simulation loss by hand: encoder rows, then T steps of x⁺ = A x + B u + b + f, ŷ = C x + D u + b + h."""
    z = torch.cat([y_past[:, -NA:], u_past[:, -NB:].reshape(u_past.shape[0], -1)], dim=1)
    x = z @ p["enc.linear.weight"].T + p["enc.linear.bias"]
    x = (
        x
        + torch.tanh(z @ p["enc.residual.inner.weight"].T + p["enc.residual.inner.bias"])
        @ p["enc.residual.outer.weight"].T
    )
    ys = []
    for k in range(u.shape[1]):
        zk = torch.cat([x, u[:, k]], dim=1)
        f = torch.tanh(zk @ p["net.f.inner.weight"].T + p["net.f.inner.bias"]) @ p["net.f.outer.weight"].T
        h = torch.tanh(zk @ p["net.h.inner.weight"].T + p["net.h.inner.bias"]) @ p["net.h.outer.weight"].T
        ys.append((x @ p["net.C"].T + u[:, k] @ p["net.D"].T + p["net.by"] + h)[:, 0])
        x = x @ p["net.A"].T + u[:, k] @ p["net.B"].T + p["net.bx"] + f
    return torch.mean((torch.stack(ys, dim=1) - target) ** 2)


def _plain_epoch(rec: Record, s: TrainingSettings) -> float:
    """The same epoch as ``run_epoch`` in plain torch: same batches (same generator), Adam, clipping, lr schedule."""
    p = _plain_params(*_model())
    opt = torch.optim.Adam(list(p.values()), lr=s.lr)
    gen, L, total, losses = torch.Generator().manual_seed(0), max(NA, NB), s.epochs * BATCHES, []
    for step in range(BATCHES):
        starts = torch.randint(L, rec.split - HORIZON + 1, (BATCH,), generator=gen)
        idx = starts[:, None] + torch.arange(-L, HORIZON)[None, :]
        yw, uw = rec.y[idx], rec.u[idx]
        loss = _plain_loss(p, yw[:, :L], uw[:, :L], uw[:, L:], yw[:, L:])
        for g in opt.param_groups:
            g["lr"] = s.lr_final + 0.5 * (s.lr - s.lr_final) * (1 + math.cos(math.pi * step / total))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(list(p.values()), s.clip)
        opt.step()
        losses.append(float(loss.detach()))
    return float(np.mean(losses))


def test_bench_neural_epoch(benchmark, interleaved, rounds) -> None:
    """One training epoch (10 Adam steps on 32 subsections of 50 samples); ref: the same epoch in plain torch."""
    rec, s = _record(), _settings()
    # the reference computes the same loss as the workbench on the same model and batch: the same work
    net, enc = _model()
    parts = _first_batch(rec)
    np.testing.assert_allclose(
        float(simulation_loss(net, enc, parts)), float(_plain_loss(_plain_params(net, enc), *parts)), rtol=1e-10
    )
    loss = interleaved.run(
        lambda: _workbench_epoch(rec, s),
        {
            "torch": Ref(
                f"the epoch in plain torch ({BATCHES} steps, B={BATCH}, T={HORIZON})", lambda: _plain_epoch(rec, s)
            )
        },
        rounds=rounds,
    )
    interleaved.report(
        {"ratio_to_torch_epoch": "torch"},
        steps=BATCHES,
        batch=BATCH,
        horizon=HORIZON,
        ms_per_step=1e3 * interleaved.target.best_cpu / BATCHES,
    )
    assert math.isfinite(loss) and loss > 0


def _first_batch(rec: Record) -> tuple[torch.Tensor, ...]:
    """The subsections of the first batch both epochs draw (generator seed 0)."""
    L = max(NA, NB)
    starts = torch.randint(L, rec.split - HORIZON + 1, (BATCH,), generator=torch.Generator().manual_seed(0))
    return subsections(rec, starts, L, HORIZON)
