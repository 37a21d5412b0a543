"""Adam (Kingma & Ba 2015) on plain tensors, the arithmetic of ``torch.optim.Adam`` on the CPU.

``torch.optim.Adam`` imports ``torch._dynamo`` on its first ``__init__``/``step`` (torch/_compile.py,
``_disable_dynamo``): ~2.8 s of CPU once per process, for an optimiser that never compiles anything here.
:class:`Adam` is its CPU single-tensor branch (``torch.optim.adam._single_tensor_adam``: not capturable,
not differentiable, no weight decay, no AMSGrad, not maximising), operation for operation, so the
parameters it leaves are the same to the last bit (tested against ``torch.optim.Adam``)::

    m ← m.lerp(g, 1 − β₁);   v ← β₂ v + (1 − β₂) g²
    θ ← θ − (lr / (1 − β₁ᵗ)) · m / (√v / √(1 − β₂ᵗ) + ε)

with the step count t a float, the state created (zeros) at a parameter's first step, and parameters
whose gradient is None skipped.

The parameters that share a step count are updated together by torch's ``_foreach_*`` operations (a third
less per-step dispatch than one call per tensor: 105 → 70 µs for the RBF's five parameters). On the CPU
those loop over the tensors calling the same single-tensor kernels, so the result is unchanged to the bit.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class Adam:
    """Adam over ``params`` with torch's defaults (betas (0.9, 0.999), eps 1e-8).

    Parameters
    ----------
    params : iterable of torch.Tensor
        The tensors to optimise (any shapes; leaf tensors that require grad).
    lr : float
        Learning rate.
    betas : tuple of float
        (β₁, β₂): decay of the first and second moment averages.
    eps : float
        Added to the denominator.
    """

    def __init__(
        self,
        params: Iterable[torch.Tensor],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.params: list[torch.Tensor] = list(params)
        self.lr, self.beta1, self.beta2, self.eps = float(lr), float(betas[0]), float(betas[1]), float(eps)
        #: per parameter (by position): [step count t, m (shape of the parameter), v (likewise)]
        self.state: dict[int, list] = {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Drop the parameters' gradients (``set_to_none``) or zero them in place."""
        for p in self.params:
            if p.grad is None:
                continue
            if set_to_none:
                p.grad = None
            else:
                p.grad.detach_()
                p.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One Adam update of every parameter that has a gradient."""
        groups: dict[float, list[int]] = {}
        for i, p in enumerate(self.params):
            if p.grad is None:
                continue
            st = self.state.get(i)
            if st is None:
                st = self.state[i] = [
                    0.0,
                    torch.zeros_like(p, memory_format=torch.preserve_format),
                    torch.zeros_like(p, memory_format=torch.preserve_format),
                ]
            st[0] += 1.0
            groups.setdefault(st[0], []).append(i)
        for step, idx in groups.items():
            self._update(step, idx)

    def _update(self, step: float, idx: list[int]) -> None:
        """The update of the parameters ``idx``, all at step count ``step``."""
        beta1, beta2, lr, eps = self.beta1, self.beta2, self.lr, self.eps
        params = [self.params[i] for i in idx]
        grads = [p.grad for p in params]
        exp_avgs = [self.state[i][1] for i in idx]
        exp_avg_sqs = [self.state[i][2] for i in idx]
        torch._foreach_lerp_(exp_avgs, grads, 1 - beta1)
        torch._foreach_mul_(exp_avg_sqs, beta2)
        torch._foreach_addcmul_(exp_avg_sqs, grads, grads, value=1 - beta2)
        bias_correction1 = 1 - beta1**step
        bias_correction2_sqrt = (1 - beta2**step) ** 0.5
        denom = torch._foreach_sqrt(exp_avg_sqs)
        torch._foreach_div_(denom, bias_correction2_sqrt)
        torch._foreach_add_(denom, eps)
        torch._foreach_addcdiv_(params, exp_avgs, denom, value=-(lr / bias_correction1))
