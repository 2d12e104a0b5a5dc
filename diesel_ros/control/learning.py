"""The recursive Gauss-Newton learning law of the paper, eqs. (16), (17) and (21).

``update_eq21`` is the hot path: two rank-one updates of P by the matrix inversion lemma
and one weight step. ``update_eq16`` is the direct form with an explicit Hessian R_t and a
linear solve; it exists so a test can check that the two agree, not for use at run time.

Guards (all documented parameters of :class:`LearningConfig`; the defaults are the paper's
algorithm, which is stable with them as set): a forgetting factor (1 = none, the paper), a
bound on trace(P) (only active with forgetting, since without it P never grows), a bound
on the norm of one weight step (off by default). The rank-one terms are formed so that P
stays exactly symmetric, and one whose denominator is not positive (round-off has broken
positive definiteness) is left out. An update that would make the weights or P
non-finite is refused whole (the caller counts it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import dger as _dger

from .errors import ControlConfigError


@dataclass(frozen=True)
class LearningConfig:
    """Parameters of the learning law; defaults follow the paper (no forgetting, no limits).

    ``p0``: P0 = p0 * I, i.e. R_0 = I / p0, the initial inverse Hessian. With normalised
    signals and weights of order one, p0 = 10 lets the first samples move the weights by
    O(1) without being unbounded; smaller values learn more cautiously.

    ``weighted_hessian``: the paper's eq. (21) updates P with the unweighted Psi_y and
    Psi_z although the criterion (20) weights them by eta_y, eta_z. False (default) keeps
    the paper's form; True uses sqrt(eta) * Psi in the rank-one updates, the exact
    Gauss-Newton Hessian of (20).
    """

    p0: float = 10.0
    forgetting: float = 1.0  #: lambda in (0, 1]; P_{t-1} / lambda before the update
    trace_max: float = math.inf  #: P is scaled down when trace(P) exceeds this
    step_max: float = math.inf  #: bound on ||W^t - W^{t-1}||_2 (the step is scaled down)
    weighted_hessian: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.p0) and self.p0 > 0):
            raise ControlConfigError(f"p0 must be finite and > 0, got {self.p0!r}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ControlConfigError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if not self.trace_max > 0:
            raise ControlConfigError(f"trace_max must be > 0, got {self.trace_max!r}")
        if not self.step_max > 0:
            raise ControlConfigError(f"step_max must be > 0, got {self.step_max!r}")


def _downdate(P: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, float]:
    """P - P psi psi^T P / (1 + psi^T P psi) (matrix inversion lemma), and the denominator.

    Computed in place on ``P`` (a private C-ordered copy) as P - a a^T with a = P psi /
    sqrt(den), by BLAS ``dger`` on P's transpose: about 2 us against 9 us for
    ``np.outer`` plus a subtraction. With alpha = -1 every term is -(a_i a_j), bitwise
    equal to -(a_j a_i), so a symmetric P stays exactly symmetric. A positive definite P
    gives den >= 1; den <= 0 means round-off broke that, and the rank-one term is left out
    rather than making P indefinite.
    """
    Pp = P @ psi
    den = 1.0 + float(psi @ Pp)
    if den > 0.0 and math.isfinite(den):
        a = Pp * (1.0 / math.sqrt(den))
        P = _dger(-1.0, a, a, a=P.T, overwrite_a=1).T
    return P, den


def update_eq21(
    w: np.ndarray,
    P: np.ndarray,
    e_y: float,
    psi_y: np.ndarray,
    e_z: float,
    psi_z: np.ndarray,
    eta_y: float = 1.0,
    eta_z: float = 0.0,
    config: LearningConfig | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """One step of eq. (21): new (w, P), or None when the step was not finite.

    eq. (21):
        M   = P_{t-1} - P_{t-1} Psi_y Psi_y^T P_{t-1} / (1 + Psi_y^T P_{t-1} Psi_y)
        P_t = M - M Psi_z Psi_z^T M / (1 + Psi_z^T M Psi_z)
        W^t = W^{t-1} - P_t (eta_y e_y Psi_y + eta_z e_z Psi_z)
    with Psi = d e / d W (so Psi = -dY/dW). ``w`` and ``P`` are not modified; the guards
    of ``config`` (forgetting, trace bound, step bound) are applied around the equations.
    """
    cfg = config or _DEFAULT
    P = np.array(P, dtype=float, order="C")  # private copy, updated in place below
    if cfg.forgetting != 1.0:
        P *= 1.0 / cfg.forgetting
    if cfg.weighted_hessian:
        psi_y, psi_z = math.sqrt(eta_y) * psi_y, math.sqrt(eta_z) * psi_z
        g = math.sqrt(eta_y) * e_y * psi_y + math.sqrt(eta_z) * e_z * psi_z
    else:
        g = eta_y * e_y * psi_y + eta_z * e_z * psi_z
    with np.errstate(all="ignore"):  # non-finite results are refused below, not warned
        M, den_y = _downdate(P, psi_y)  # M
        P_t, den_z = _downdate(M, psi_z)  # P_t
        step = P_t @ g  # W^t = W^{t-1} - P_t (eta_y e_y Psi_y + eta_z e_z Psi_z)
    if cfg.step_max != math.inf:
        norm = math.sqrt(float(step @ step))
        if norm > cfg.step_max:
            step *= cfg.step_max / norm
    trace = float(np.trace(P_t))
    if trace > cfg.trace_max:
        P_t = P_t * (cfg.trace_max / trace)
    # Finite denominators mean finite P psi; an overflow of a a^T shows on the diagonal,
    # hence in the trace: these scalar checks cover P without scanning its n^2 entries.
    if not (math.isfinite(den_y) and math.isfinite(den_z) and math.isfinite(trace)
            and np.isfinite(step).all()):
        return None
    return w - step, P_t


def update_eq16(
    w: np.ndarray,
    R: np.ndarray,
    e_y: float,
    psi_y: np.ndarray,
    e_z: float = 0.0,
    psi_z: np.ndarray | None = None,
    eta_y: float = 1.0,
    eta_z: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Direct form of eq. (16), extended to two outputs as eq. (21) implies; for tests.

    eq. (16):  R_t = R_{t-1} + Psi_y Psi_y^T (+ Psi_z Psi_z^T),
               W^t = W^{t-1} - R_t^{-1} (eta_y e_y Psi_y + eta_z e_z Psi_z).
    Returns (w, R) with the Hessian approximation R_t, not its inverse.
    """
    R = R + np.outer(psi_y, psi_y)
    g = eta_y * e_y * psi_y
    if psi_z is not None:
        R = R + np.outer(psi_z, psi_z)
        g = g + eta_z * e_z * psi_z
    return w - np.linalg.solve(R, g), R


def initial_p(n_weights: int, config: LearningConfig | None = None) -> np.ndarray:
    """P0 = p0 * I."""
    return (config or _DEFAULT).p0 * np.eye(n_weights)


_DEFAULT = LearningConfig()
