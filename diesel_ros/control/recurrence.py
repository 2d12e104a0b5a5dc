"""dT/dW through NN_U's own opacity input: the recurrent gradient of eq. (21) (numpy form).

NN_U reads x(k) = (1 - a) Op_hat(k+d-1) + a x(k-1) (eq. (23)'s fifth input, smoothed),
and Op_hat(k+d-1) depends on the command T(k-1) that NN_U gave one sample earlier. So the
weights reach T(k) twice: directly, and through the opacity the previous command is about
to cause. Eq. (19) keeps the first path only (the inputs as independent of W); eq. (21)
then never sees the loop T(k-1) -> Op_hat -> T(k), whose gain at a tip-in reached -0.96
per sample and made the command alternate (docs/COMPARE.md). The total derivative, carried
from sample to sample as real-time recurrent learning does:

    Gx(k) = dx(k)/dW = (1 - a) dOp_hat(k+d-1)/dT(k-1) G(k-1) + a Gx(k-1),   Gx(0) = 0
    G(k)  = dT(k)/dW = dU(k)/dW + dU(k)/dx * Gx(k),                        G(0) = dU(0)/dW

and eq. (21) at k+1 takes G(k) where the paper takes dU(k)/dW. Only the newest command's
path through the direct model is followed (dOp_hat/dT(k-1), the Jacobian the learning
already has), and the speed inputs stay measurements, as in eq. (19). A loop gain near
or past one makes G grow from sample to sample, so ||G(k)|| is capped at ``cap`` times
||dU(k)/dW|| (the direction kept): the usual clipping of a recurrent gradient.

This module is the numpy reference of the controller's numpy route; the compiled routes
do the same arithmetic in :func:`.kernels.learn_and_command`.
"""

from __future__ import annotations

import numpy as np


def carry_opacity_path(gx: np.ndarray, g_prev: np.ndarray, d_x: float, a: float,
                       first: bool) -> None:
    """Gx(k) from Gx(k-1) and G(k-1), in place on ``gx``.

    ``d_x`` = dx(k)/dT(k-1) = (1 - a) dOp_hat(k+d-1)/dT(k-1); ``first``: sample 0, where
    no earlier command exists and Gx is zero.
    """
    if first:
        gx[:] = 0.0
        return
    gx *= a
    gx += d_x * g_prev


def total_gradient(grad: np.ndarray, gx: np.ndarray, du_dx: float, cap: float) -> None:
    """G(k) = dU/dW + dU/dx Gx(k), in place on ``grad`` (dU(k)/dW on entry), capped."""
    n_u = float(np.sqrt(np.einsum("i,i->", grad, grad)))
    grad += du_dx * gx
    n_t = float(np.sqrt(np.einsum("i,i->", grad, grad)))
    if n_t > cap * n_u:
        grad *= cap * n_u / n_t
