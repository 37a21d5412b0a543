"""The RBF's own Adam and its compiled free-run recursion against torch (docs/design.md, "The compiled RBF
recursion"): the Adam bit for bit against ``torch.optim.Adam``; the recursion's forward against the torch
loop it replaced (kept here as the reference), its gradients against autograd through that loop and
``gradcheck``, and a whole fit's loss history against a fit through the reference."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from workbench.data import Dataset
from workbench.pipelines.rbf import RBFFitted, RBFPipeline
from workbench.rbf.adam import Adam
from workbench.rbf.network import RBFNet
from workbench.rbf.parts import FreeRun, Network, OneStep, Runtime
from workbench.rbf.recursion import free_run

F64 = torch.float64


# ------------------------------------------------------------------ the reference: the torch loop
def reference_free_run(base, A, Bq, w, off, ly, hist0, a, b) -> torch.Tensor:
    """The free run as the torch loop of ``RBFFitted._run`` before the compiled kernel (differentiable)."""
    ny = hist0.shape[1]
    hist, outs = hist0, []
    for j in range(base.shape[1]):
        zy = hist * a + b  # (B, ny)
        v = torch.exp(-(base[:, j] + (zy * zy) @ A + zy @ Bq)) @ w + off[:, j]
        if ly is not None:
            v = v + zy @ ly
        outs.append(v)
        hist = torch.cat([v.unsqueeze(-1), hist[:, :-1]], dim=1) if ny > 1 else v.unsqueeze(-1)
    return torch.stack(outs, dim=1)


def reference_run(self: RBFFitted, part, ystd0: torch.Tensor, start: int, stop: int) -> torch.Tensor:
    """``RBFFitted._run`` through :func:`reference_free_run` (to monkeypatch in for a whole fit)."""
    d2u, liu = part
    ny = self.ylag
    if stop <= start:
        return ystd0.new_zeros(ystd0.shape[0], 0)
    a = self.y_std / self._xs[:ny]
    b = (self.y_mean - self._xm[:ny]) / self._xs[:ny]
    A, Bq, c0 = self.net.quadratic_form(slice(0, ny))
    ly = None if self.net.linear is None else self.net.linear[:ny]
    return reference_free_run(
        d2u[:, start:stop] + c0, A, Bq, self.net.weight, liu[:, start:stop] + self.net.bias, ly, ystd0, a, b
    )


def random_case(ny: int, linear: bool, B: int = 3, n: int = 60, C: int = 7, seed: int = 0) -> list:
    """Arguments of a stable free run: (base, A, Bq, w, off, ly, hist0, a, b) of a random network with
    ``ny`` output lags and two input lags (the input part's squared distances as base)."""
    g = torch.Generator().manual_seed(seed)
    D = ny + 2
    net = RBFNet(
        torch.randn(C, D, generator=g, dtype=F64),
        0.3 * torch.randn(C, D, generator=g, dtype=F64),
        torch.randn(C, generator=g, dtype=F64) / C,
        torch.tensor(0.1, dtype=F64),
        0.3 * torch.randn(D, generator=g, dtype=F64) / D if linear else None,
    )
    zu = torch.randn(B, n, 2, generator=g, dtype=F64)
    with torch.no_grad():
        A, Bq, c0 = net.quadratic_form(slice(0, ny))
        base = net.sqdist(zu, slice(ny, None)) + c0
        off = torch.randn(B, n, generator=g, dtype=F64) * 0.1 + net.bias
        ly = None if net.linear is None else net.linear[:ny].clone()
    hist0 = torch.randn(B, ny, generator=g, dtype=F64)
    a = 0.5 + torch.rand(ny, generator=g, dtype=F64)
    b = 0.1 * torch.randn(ny, generator=g, dtype=F64)
    return [base, A.clone(), Bq.clone(), net.weight.detach().clone(), off, ly, hist0, a, b]


CASES = [(ny, lin) for ny in (1, 2, 6) for lin in (True, False)]


# ------------------------------------------------------------------ the recursion
@pytest.mark.parametrize(("ny", "linear"), CASES)
def test_forward_equals_the_torch_loop(ny: int, linear: bool) -> None:
    args = random_case(ny, linear)
    want = reference_free_run(*args)
    with torch.no_grad():
        got = free_run(*args)
    assert got.shape == want.shape and got.dtype == F64
    np.testing.assert_allclose(got.numpy(), want.numpy(), rtol=1e-13, atol=1e-13 * float(want.abs().max()))
    got_grad = free_run(*(t.clone().requires_grad_(i < 7) if t is not None else None for i, t in enumerate(args)))
    np.testing.assert_allclose(got_grad.detach().numpy(), got.numpy(), rtol=0, atol=0)  # same kernel both ways


@pytest.mark.parametrize(("ny", "linear"), CASES)
def test_gradients_equal_autograd_through_the_torch_loop(ny: int, linear: bool) -> None:
    args = random_case(ny, linear, seed=1)
    diff = [0, 1, 2, 3, 4, 6] + ([5] if linear else [])  # a, b constants

    def grads(fn) -> list[torch.Tensor]:
        xs = [t.clone().requires_grad_(i in diff) if t is not None else None for i, t in enumerate(args)]
        g = torch.Generator().manual_seed(7)
        out = fn(*xs)
        weight = torch.randn(out.shape, generator=g, dtype=F64)
        (out * weight).sum().backward()
        return [xs[i].grad for i in diff]

    for got, want in zip(grads(free_run), grads(reference_free_run)):
        scale = float(want.abs().max())
        np.testing.assert_allclose(got.numpy(), want.numpy(), rtol=1e-11, atol=1e-12 * scale)


def test_gradcheck_small_case() -> None:
    args = random_case(2, True, B=2, n=5, C=3, seed=2)
    xs = tuple(t.clone().requires_grad_(i < 7) for i, t in enumerate(args))
    assert torch.autograd.gradcheck(free_run, xs, eps=1e-6, atol=1e-8, rtol=1e-6)


def test_grad_of_only_some_inputs_and_constant_standardisation() -> None:
    base, A, Bq, w, off, ly, hist0, a, b = random_case(1, True, seed=3)
    w = w.clone().requires_grad_(True)
    free_run(base, A, Bq, w, off, ly, hist0, a, b).sum().backward()
    assert w.grad is not None and torch.isfinite(w.grad).all()
    with pytest.raises(ValueError, match="constants"):
        free_run(base, A, Bq, w, off, ly, hist0, a.clone().requires_grad_(True), b)


# ------------------------------------------------------------------ Adam
def test_adam_is_bit_identical_to_torch_adam() -> None:
    nets = []
    for _ in range(2):
        g = torch.Generator().manual_seed(5)
        nets.append(
            RBFNet(
                torch.randn(6, 4, generator=g, dtype=F64),
                0.2 * torch.randn(6, 4, generator=g, dtype=F64),
                torch.randn(6, generator=g, dtype=F64),
                torch.tensor(0.0, dtype=F64),
                torch.randn(4, generator=g, dtype=F64),
            )
        )
    ours, theirs = Adam(nets[0].parameters(), lr=0.01), torch.optim.Adam(nets[1].parameters(), lr=0.01)
    z = torch.randn(50, 4, generator=torch.Generator().manual_seed(6), dtype=F64)
    for step in range(40):
        for net, opt in ((nets[0], ours), (nets[1], theirs)):
            opt.zero_grad(set_to_none=True)
            loss = ((net(z) - z[:, 0]) ** 2).mean()
            if step % 4 == 3:  # a step where the linear part has no gradient: skipped by both
                net.linear.requires_grad_(False)
                loss = ((net(z) - z[:, 0]) ** 2).mean()
            loss.backward()
            opt.step()
            net.linear.requires_grad_(True)
    for p, q in zip(nets[0].parameters(), nets[1].parameters()):
        assert torch.equal(p, q)


def test_training_does_not_import_dynamo() -> None:
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from workbench.data import Dataset
        from workbench.pipelines.rbf import FreeRun, Network, OneStep, RBFPipeline, Runtime
        n = 200
        u = np.sin(np.arange(n) * 0.1)
        y = np.zeros(n)
        for k in range(1, n):
            y[k] = 0.5 * y[k - 1] + u[k - 1]
        ds = Dataset(name="d", t=np.arange(n) * 0.01, inputs={"u": u}, output=y, output_name="y")
        RBFPipeline(
            network=Network(n_centers=4),
            one_step=OneStep(epochs=2),
            free_run=FreeRun(epochs=2, window=30, tbptt=10),
            runtime=Runtime(log_every=0),
        ).fit(ds)
        assert "torch._dynamo" not in sys.modules, "torch._dynamo was imported"
        print("ok")
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


# ------------------------------------------------------------------ a whole fit
def _second_order(n: int = 500, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    w = np.convolve(rng.standard_normal(n + 4), np.ones(5) / 5, mode="valid")[:n]
    u = w / np.max(np.abs(w))
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 1.3 * y[k - 1] - 0.6 * y[k - 2] + 0.5 * np.tanh(u[k - 1])
    return Dataset(name="so", t=np.arange(n) * 0.01, inputs={"u": u}, output=y, output_name="y")


@pytest.mark.parametrize("linear", [True, False])
def test_fit_loss_history_equals_the_reference_path(monkeypatch, linear: bool) -> None:
    ds = _second_order()
    kw = dict(
        ylag=2,
        xlag=2,
        network=Network(n_centers=8, linear=linear),
        one_step=OneStep(epochs=3, lr=0.02),
        free_run=FreeRun(epochs=4, window=40, tbptt=15),
        runtime=Runtime(log_every=0),
    )
    got = RBFPipeline(**kw).fit(ds)
    monkeypatch.setattr(RBFFitted, "_run", reference_run)
    want = RBFPipeline(**kw).fit(ds)
    assert got.training_.epochs_free_run == want.training_.epochs_free_run == 4
    for key in ("train", "heldout"):
        np.testing.assert_allclose(got.loss_history_[key], want.loss_history_[key], rtol=1e-9, atol=0)
    np.testing.assert_allclose(got.simulate(ds).y, want.simulate(ds).y, rtol=1e-9, atol=1e-12)
