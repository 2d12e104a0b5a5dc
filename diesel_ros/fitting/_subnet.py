"""The torch network of the deep model (imported only by :mod:`.deep`, never by nodes).

SUBNET structure (Beintema, Toth and Schoukens, 2021): an encoder maps the last
``n_lag`` inputs and outputs to the state x(t); a residual neural state-space model

    x(t+1) = x(t) + f(x(t), u(t)),    yhat(t) = h(x(t), u(t))

runs from it. f and h are one-hidden-layer tanh networks, h with a linear bypass.
"""

from __future__ import annotations

import torch
from torch import nn


def _mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(), nn.Linear(hidden, n_out))


class Subnet(nn.Module):
    """Encoder, state transition and output map (normalised units)."""

    def __init__(self, n_u: int, n_lag: int, nx: int, hidden: int) -> None:
        super().__init__()
        self.n_u, self.n_lag, self.nx = n_u, n_lag, nx
        self.encoder = _mlp(n_lag * (n_u + 1), hidden, nx)
        self.f = _mlp(nx + n_u, hidden, nx)
        self.h = _mlp(nx + n_u, hidden, 1)
        self.h_lin = nn.Linear(nx + n_u, 1)
        last = self.f[2]
        assert isinstance(last, nn.Linear)
        with torch.no_grad():  # start near x(t+1) = x(t): a stable, slow initial model
            last.weight.mul_(0.1)
            last.bias.zero_()

    def forward(self, u_past: torch.Tensor, y_past: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Simulate from the encoded state; returns the (B x T) outputs.

        Args:
            u_past: (B x n_lag x n_u) inputs before the first output.
            y_past: (B x n_lag) outputs before the first output.
            u: (B x T) inputs of the simulated samples.
        """
        x = self.encoder(torch.cat([u_past.flatten(1), y_past], dim=1))
        out = []
        for t in range(u.shape[1]):
            xu = torch.cat([x, u[:, t]], dim=1)
            out.append((self.h(xu) + self.h_lin(xu))[:, 0])
            x = x + self.f(xu)
        return torch.stack(out, dim=1)
