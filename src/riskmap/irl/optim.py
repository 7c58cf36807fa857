"""Adam with its state per ensemble member, so a step moves only the members that were trained.

One ``torch.optim.Adam`` over an ensemble keeps one step count and one pair of moments per
weight: after a batch that did not draw member e, e's gradient is 0 but its first moment still
moves e's weights (by about the step size), and the bias correction counts steps e never took.
``MemberAdam`` is the same update (Kingma and Ba 2015, Algorithm 1, in torch's arithmetic:
p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)) with t, m and v advanced only for
the rows of the members a step names. Parameters shared by all members (the ``shared`` layout)
are updated on every step with their own step count.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from riskmap.costmaps.networks import CostmapEnsemble


class MemberAdam:
    """Adam whose moments and step counts are per member (see the module docstring)."""

    def __init__(
        self,
        net: CostmapEnsemble,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        if not lr > 0:
            raise ValueError(f"lr must be > 0, got {lr}")
        self.lr, self.betas, self.eps = lr, betas, eps
        self.num_members = net.num_members
        blocks = net.member_blocks()
        self.params = {n: p for n, p in net.named_parameters() if p.requires_grad}
        self.blocks = {n: blocks[n] for n in self.params}
        self.state: dict[str, dict[str, torch.Tensor]] = {}
        for name, p in self.params.items():
            block = self.blocks[name]
            count = 1 if block is None else self.num_members
            if block is not None and p.shape[0] != block * self.num_members:
                raise ValueError(
                    f"parameter {name} has {p.shape[0]} rows, not {block} per member x "
                    f"{self.num_members} members"
                )
            self.state[name] = {
                "exp_avg": torch.zeros_like(p),
                "exp_avg_sq": torch.zeros_like(p),
                "step": torch.zeros(count, dtype=torch.float64),  # [E] or [1]
            }

    def zero_grad(self) -> None:
        for p in self.params.values():
            p.grad = None

    @torch.no_grad()
    def step(self, members: Sequence[int]) -> None:
        """One Adam step for the members named (repeats allowed) and every shared parameter."""
        active = torch.zeros(self.num_members, dtype=torch.bool)
        for e in members:
            if not 0 <= int(e) < self.num_members:
                raise ValueError(f"member {e} is not in [0, {self.num_members})")
            active[int(e)] = True
        beta1, beta2 = self.betas
        for name, p in self.params.items():
            if p.grad is None:
                continue
            state, block = self.state[name], self.blocks[name]
            if block is None:
                rows = torch.ones(p.shape[0], dtype=torch.bool)
                state["step"] += 1
                steps = state["step"].expand(p.shape[0])
            else:
                owner = torch.arange(p.shape[0]) // block  # [rows] member of each row
                rows = active[owner]
                state["step"] += active.to(torch.float64)
                steps = state["step"][owner]
            if not rows.any():
                continue
            rows, steps = rows.to(p.device), steps.to(p.device)  # the step counts stay on the CPU
            shape = (-1,) + (1,) * (p.ndim - 1)
            grad = p.grad
            m, v = state["exp_avg"], state["exp_avg_sq"]
            m[rows] = beta1 * m[rows] + (1 - beta1) * grad[rows]
            v[rows] = beta2 * v[rows] + (1 - beta2) * grad[rows] * grad[rows]
            t = steps[rows]
            correction1 = (1 - beta1**t).to(p.dtype).reshape(shape)
            root2 = (1 - beta2**t).sqrt().to(p.dtype).reshape(shape)
            denom = v[rows].sqrt() / root2 + self.eps
            p[rows] = p[rows] - self.lr / correction1 * m[rows] / denom

    def state_dict(self) -> dict[str, Any]:
        """Plain tensors (for a checkpoint)."""
        return {
            "kind": "member_adam",
            "lr": self.lr,
            "state": {n: {k: t.clone() for k, t in s.items()} for n, s in self.state.items()},
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``; refuses a torch Adam's state or other parameters."""
        if saved.get("kind") != "member_adam":
            raise ValueError(
                "the checkpoint's optimizer is not a per-member Adam (model.per_member_optimizer "
                "differs)"
            )
        names = set(saved["state"])
        if names != set(self.state):
            raise ValueError(
                f"optimizer state is for parameters {sorted(names)}, not {sorted(self.state)}"
            )
        for name, tensors in saved["state"].items():
            for key, value in tensors.items():
                if tuple(value.shape) != tuple(self.state[name][key].shape):
                    raise ValueError(f"optimizer state {name}.{key} has shape {tuple(value.shape)}")
                self.state[name][key] = value.clone().to(self.state[name][key].device)
        if not math.isclose(float(saved["lr"]), self.lr):
            raise ValueError(f"optimizer was saved with lr {saved['lr']}, now {self.lr}")
