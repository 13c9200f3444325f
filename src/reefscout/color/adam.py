"""Adam for DeepSeeColor's few parameters, computing what ``torch.optim.Adam`` computes on CPU
tensors (its single-tensor path, defaults ``amsgrad=False``, no weight decay), float for float.

Why not ``torch.optim.Adam`` itself: every ``torch.optim`` optimiser imports ``torch._dynamo``
the first time it is made or stepped (``torch._disable_dynamo`` on ``add_param_group``,
``zero_grad`` and ``step``), which costs ~3 s of CPU in every process that corrects colour:
each ``reefscout color`` command, each supervisor server, each worker of an experiment's
process pool (measured in docs/design-notes.md, "The test suite's cost").  The update is the
six lines of Kingma & Ba (2015), Algorithm 1, in torch's order of operations;
``tests/test_color.py`` checks it bit for bit against ``torch.optim.Adam``.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

__all__ = ["Adam"]


class Adam:
    """``torch.optim.Adam(params, lr, betas, eps)``'s interface as DeepSeeColor uses it:
    ``param_groups`` (one group; its ``lr`` may be changed between steps), ``state`` (per
    parameter: ``step``, ``exp_avg``, ``exp_avg_sq``), :meth:`zero_grad` and :meth:`step`.

    Parameters
    ----------
    params : the tensors to optimise (``requires_grad``)
    lr : learning rate
    betas : decay rates of the first and second moment estimates
    eps : added to the denominator
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 1e-3,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        params = list(params)
        if not params:
            raise ValueError("Adam got an empty parameter list")
        if not lr >= 0 or not eps >= 0 or not all(0 <= b < 1 for b in betas):
            raise ValueError(f"Adam: lr={lr}, betas={betas}, eps={eps}; expected lr >= 0, "
                             "0 <= betas < 1 and eps >= 0")
        self.param_groups = [{"params": params, "lr": float(lr), "betas": tuple(betas),
                              "eps": float(eps)}]
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        for p in self.param_groups[0]["params"]:
            if set_to_none:
                p.grad = None
            elif p.grad is not None:
                p.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One Adam update of every parameter that has a gradient."""
        g = self.param_groups[0]
        lr, (beta1, beta2), eps = g["lr"], g["betas"], g["eps"]
        for p in g["params"]:
            if p.grad is None:
                continue
            st = self.state.get(p)
            if st is None:
                st = self.state[p] = {
                    "step": torch.tensor(0.0),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format)}
            grad, m, v = p.grad, st["exp_avg"], st["exp_avg_sq"]
            st["step"] += 1
            m.lerp_(grad, 1 - beta1)
            v.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            step = st["step"].item()
            step_size = lr / (1 - beta1**step)
            denom = (v.sqrt() / (1 - beta2**step) ** 0.5).add_(eps)
            p.addcdiv_(m, denom, value=-step_size)
