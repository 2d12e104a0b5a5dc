"""The recursive Gauss-Newton learning law of the paper, eqs. (16), (17) and (21).

P, the inverse Hessian of eq. (21), is carried as a square-root factor S with P = S S^T
(Potter's square-root form, as adaptive filtering does it). Every step of eq. (21) is
applied to S, never to P:

* a rank-one downdate P - P psi psi^T P / (1 + psi^T P psi) is S (I - a f f^T) with
  f = S^T psi and a = 1 / (den + sqrt(den)), den = 1 + f^T f. In exact arithmetic this
  is the matrix inversion lemma step of eq. (21); in floating point P = S S^T is
  symmetric positive semi-definite whatever S holds, so round-off can lose accuracy but
  never make P indefinite. (The covariance form P - a a^T loses definiteness under
  forgetting with a trace bound, where P grows in unexcited directions and shrinks to
  round-off size in excited ones: eigvalsh(P).min() = -1e81 was seen after 20 000 updates.)
* forgetting P / lambda is S / sqrt(lambda); the trace bound uses trace(P) = ||S||_F^2 and
  scales S by sqrt(trace_max / trace).

The products with S are numpy element-wise operations and reductions, not BLAS calls:
for a 71 x 71 factor they cost the same, and the result then does not depend on which
OpenBLAS kernel the CPU selects (OPENBLAS_CORETYPE), so a closed-loop run reproduces
bit for bit across kernels.

``update_eq21`` (any Psi_y, Psi_z) and ``update_eq21_along`` (the controller's case) are
the square-root form in numpy. The controller runs ``update_eq21_along``'s arithmetic
compiled (:mod:`.kernels`) and keeps this function as the reference it is tested against
(and the route of ``NeuralController.compiled = False``). ``update_eq21_covariance`` is the
form the paper writes (P itself), and ``update_eq16`` the direct form with an explicit
Hessian R_t and a linear solve; both exist so tests can check that the three agree on
well-conditioned data, not for use at run time.

Guards (all documented parameters of :class:`LearningConfig`; the defaults are the paper's
algorithm): a forgetting factor (1 = none, the paper), a bound on trace(P) (only active
with forgetting, since without it P never grows), a bound on the norm of one weight step
(off by default). An update that would make the weights or S non-finite is refused whole
(the caller counts it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ControlConfigError

#: The learning laws :class:`LearningConfig` knows (``law``).
LAWS = ("paper", "robust")


@dataclass(frozen=True)
class LearningConfig:
    """Parameters of the learning law.

    ``law="paper"`` is eq. (21) as the paper writes it, with the optional guards below
    (all off by default: no forgetting, no limits). ``law="robust"`` (the default) is
    the trust-region law of :func:`update_eq21_along`: it does not diverge at large
    eta_Op, where the paper's law does (docs/COMPARE.md has both measured), and it
    learns along the recurrent gradient (``recurrent_cap``).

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
    #: "paper": eq. (21) as written, with the guards above. "robust": the trust-region
    #: law of :func:`update_eq21_along` (weighted Hessian, bounded output and weight
    #: steps); the controller's default.
    law: str = "robust"
    #: robust law: bound on |U(k-1; W^t) - U(k-1; W^{t-1})| to first order, pump units
    output_step_max: float = 0.1
    #: robust law: bound on ||W^t - W^{t-1}|| relative to max(||W^{t-1}||, 1)
    trust_radius: float = 0.1
    #: robust law, after a saturated T(k-1): True bounds only the part of the output's move
    #: the plant feels (inside the pump range) by ``output_step_max`` and steps from the
    #: limit, as if the output sat on it (:func:`_trust_region`); False (default) bounds the
    #: whole move, the part beyond the limit included. docs/COMPARE.md has both measured:
    #: True gains on the neural plant's front but makes the physics front's medians
    #: non-monotone in eta_Op.
    project_saturated: bool = False
    #: robust law: eq. (21) along the total derivative dT/dW through NN_U's own opacity
    #: input, its norm capped at this multiple of ||dU/dW|| (:mod:`.recurrence` has the
    #: rule and why); 0: dU/dW alone, the paper's eq. (19) approximation
    recurrent_cap: float = 3.0

    @property
    def recurrence_cap(self) -> float:
        """The recurrent gradient's cap in force (0: off, dU/dW alone).

        ``recurrent_cap`` under the robust law; 0 under the paper's, whose eq. (21) is kept
        to the letter.
        """
        return self.recurrent_cap if self.law == "robust" else 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.p0) and self.p0 > 0):
            raise ControlConfigError(f"p0 must be finite and > 0, got {self.p0!r}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ControlConfigError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if not self.trace_max > 0:
            raise ControlConfigError(f"trace_max must be > 0, got {self.trace_max!r}")
        if not self.step_max > 0:
            raise ControlConfigError(f"step_max must be > 0, got {self.step_max!r}")
        if self.law not in LAWS:
            raise ControlConfigError(f"law must be one of {LAWS}, got {self.law!r}")
        if not (math.isfinite(self.recurrent_cap) and self.recurrent_cap >= 0.0):
            raise ControlConfigError(
                f"recurrent_cap must be finite and >= 0, got {self.recurrent_cap!r}")
        for name in ("output_step_max", "trust_radius"):
            if not getattr(self, name) > 0:
                raise ControlConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")


def _st_times(S: np.ndarray, v: np.ndarray) -> np.ndarray:
    """S^T v without BLAS (rows of S scaled and added in order: kernel independent)."""
    out: np.ndarray = np.einsum("ij,i->j", S, v)
    return out


def _s_times(S: np.ndarray, v: np.ndarray) -> np.ndarray:
    """S v without BLAS."""
    out: np.ndarray = np.einsum("ij,j->i", S, v)
    return out


def _potter(S: np.ndarray, psi: np.ndarray) -> float:
    """S <- S (I - a f f^T), f = S^T psi: P - P psi psi^T P / (1 + psi^T P psi) on P = S S^T.

    In place on ``S``; returns den = 1 + psi^T P psi (>= 1 for any S; not finite when
    S or psi overflowed, which the caller checks).
    """
    f = _st_times(S, psi)
    ff = float(np.einsum("i,i->", f, f))
    den = 1.0 + ff
    if ff > 0.0 and math.isfinite(den):
        a = 1.0 / (den + math.sqrt(den))
        Sf = _s_times(S, f)
        Sf *= a
        S -= Sf[:, None] * f[None, :]
    return den


def update_eq21(
    w: np.ndarray,
    S: np.ndarray,
    e_y: float,
    psi_y: np.ndarray,
    e_z: float,
    psi_z: np.ndarray,
    eta_y: float = 1.0,
    eta_z: float = 0.0,
    config: LearningConfig | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """One step of eq. (21) on the factor S of P = S S^T: new (w, S), or None if not finite.

    eq. (21):
        M   = P_{t-1} - P_{t-1} Psi_y Psi_y^T P_{t-1} / (1 + Psi_y^T P_{t-1} Psi_y)
        P_t = M - M Psi_z Psi_z^T M / (1 + Psi_z^T M Psi_z)
        W^t = W^{t-1} - P_t (eta_y e_y Psi_y + eta_z e_z Psi_z)
    with Psi = d e / d W (so Psi = -dY/dW), each downdate done by Potter's form on S (the
    module docstring). ``w`` and ``S`` are not modified; the guards of ``config``
    (forgetting, trace bound, step bound) are applied around the equations.
    """
    cfg = config or _DEFAULT
    if cfg.law != "paper":
        raise ControlConfigError(
            f"update_eq21 is the paper's law for any Psi_y, Psi_z; law={cfg.law!r} is defined "
            "for the controller's shared direction: use update_eq21_along"
        )
    S = np.array(S, dtype=float, order="C")  # private copy, updated in place below
    if cfg.forgetting != 1.0:
        S *= 1.0 / math.sqrt(cfg.forgetting)
    if cfg.weighted_hessian:
        psi_y, psi_z = math.sqrt(eta_y) * psi_y, math.sqrt(eta_z) * psi_z
        g = math.sqrt(eta_y) * e_y * psi_y + math.sqrt(eta_z) * e_z * psi_z
    else:
        g = eta_y * e_y * psi_y + eta_z * e_z * psi_z
    with np.errstate(all="ignore"):  # non-finite results are refused below, not warned
        den_y = _potter(S, psi_y)  # M = S_M S_M^T
        den_z = _potter(S, psi_z)  # P_t = S S^T
        step = _s_times(S, _st_times(S, g))  # P_t (eta_y e_y Psi_y + eta_z e_z Psi_z)
        trace = float(np.einsum("ij,ij->", S, S))  # trace(P_t) = ||S||_F^2
    if _guard(step, S, trace, cfg, den_y, den_z) is None:
        return None
    return w - step, S


def _guard(step: np.ndarray, S: np.ndarray, trace: float, cfg: LearningConfig,
           *denominators: float) -> float | None:
    """The guards both forms of eq. (21) end with; the trace after them, or None.

    In place: ``step`` is scaled down to ``cfg.step_max`` when longer, ``S`` so that
    trace(S S^T) stays at most ``cfg.trace_max``. None when the update is not finite:
    an overflow anywhere in S shows in ||S||_F^2 (``trace``), and finite denominators
    1 + psi^T P psi mean finite S^T psi, so these scalar checks and one over ``step``
    cover S without scanning its n^2 entries again.
    """
    if cfg.step_max != math.inf:
        norm = math.sqrt(float(np.einsum("i,i->", step, step)))
        if norm > cfg.step_max:
            step *= cfg.step_max / norm
    if trace > cfg.trace_max:
        S *= math.sqrt(cfg.trace_max / trace)
        trace = cfg.trace_max
    if not (all(math.isfinite(d) for d in denominators) and math.isfinite(trace)
            and np.isfinite(step).all()):
        return None
    return trace


def update_eq21_along(
    w: np.ndarray,
    S: np.ndarray,
    g: np.ndarray,
    e_y: float,
    c_y: float,
    e_z: float,
    c_z: float,
    eta_y: float = 1.0,
    eta_z: float = 0.0,
    config: LearningConfig | None = None,
    saturation: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """:func:`update_eq21` for Psi_y = c_y g and Psi_z = c_z g, the controller's case.

    In the controller both sensitivities are the network gradient g = dU(k-1)/dW times a
    scalar Jacobian (eq. (19)), so the two rank-one terms of eq. (21) share the direction
    g and add up to one: R_t = R_{t-1} + q^2 g g^T with q^2 = c_y^2 + c_z^2 (eta-weighted
    with ``weighted_hessian``). One Potter downdate with f = q S^T g then gives P_t, and
    the step needs no further product with S: P_t g = P_{t-1} g / den, so
    W^t = W^{t-1} - gamma S (S^T g) / den with gamma = eta_y e_y c_y + eta_z e_z c_z.
    Exactly eq. (21) in exact arithmetic, at about half the cost of the general form.

    With ``config.law == "robust"`` the Hessian is the weighted one (``weighted_hessian``)
    and the step is shrunk into the trust regions of :func:`_trust_region`; P itself is
    updated as eq. (21) says. ``saturation`` is U(k-1) - T(k-1), how far the network's
    output lay beyond the pump limit it was clipped to (0 when it was not).

    Returns:
        (w, S, trace(P_t)), or None when the update is not finite.
    """
    cfg = config or _DEFAULT
    robust = cfg.law == "robust"
    # q^2 of the combined rank-one term (eta-weighted for the exact Gauss-Newton Hessian)
    weighted = cfg.weighted_hessian or robust
    q2 = (eta_y * c_y * c_y + eta_z * c_z * c_z) if weighted else c_y * c_y + c_z * c_z
    gamma = eta_y * e_y * c_y + eta_z * e_z * c_z
    with np.errstate(all="ignore"):  # non-finite results are refused below, not warned
        S = np.array(S, dtype=float, order="C")
        if cfg.forgetting != 1.0:
            S *= 1.0 / math.sqrt(cfg.forgetting)
        h = _st_times(S, g)  # S^T g
        hh = float(np.einsum("i,i->", h, h))  # g^T P g
        Ph = _s_times(S, h)  # P g
        den = 1.0 + q2 * hh
        if q2 * hh > 0.0 and math.isfinite(den):
            a = q2 / (den + math.sqrt(den))
            S -= (a * Ph)[:, None] * h[None, :]  # Potter: S (I - a' h h^T)
        scale = gamma / den  # step = P_t g gamma = P_{t-1} g gamma / den
        if robust:
            scale *= _trust_region(scale, hh, Ph, w, cfg, saturation)
        step = Ph * scale
        trace = float(np.einsum("ij,ij->", S, S))  # trace(P_t) = ||S||_F^2
    bounded = _guard(step, S, trace, cfg, den)
    if bounded is None:
        return None
    return w - step, S, bounded


def _trust_region(scale: float, hh: float, Ph: np.ndarray, w: np.ndarray,
                  cfg: LearningConfig, saturation: float = 0.0) -> float:
    """The factor that keeps a robust-law step inside its two trust regions.

    The step is ``scale * P g``. To first order it moves the output U(k-1) by
    g . step = scale * g^T P g = scale * hh, the only change of the command the learning
    signal of this sample speaks about: bounded by ``output_step_max``. Its norm is
    bounded relative to the weights by ``trust_radius``, so that one sample can never
    throw the network far from where the Jacobians were taken (a Gauss-Newton step of
    the one-sample linearisation can, at any eta_Op once P is large).

    After a saturated T(k-1) (``saturation`` = U(k-1) - T(k-1) != 0) whose step moves the
    output back toward the pump range, with ``project_saturated``: the errors and
    Jacobians were taken at the clipped T(k-1), so the Gauss-Newton move speaks about the
    command from the limit on. The output first covers the ``|saturation|`` the plant
    never felt, then at most ``output_step_max`` inside the range: the factor can exceed 1.
    Bounding the whole move instead spends the bound beyond the limit, where the plant
    feels nothing; a network far past the pump limit at a reference step (T = 1 for one
    sample, the opacity peak of the sweep) then needs many passes to come back. The
    weight radius still applies.
    """
    factor = 1.0
    du = abs(scale) * hh
    if cfg.project_saturated and saturation * scale > 0.0 and du > 0.0:
        factor = (abs(saturation) + min(du, cfg.output_step_max)) / du
    elif du > cfg.output_step_max:
        factor = cfg.output_step_max / du
    norm = abs(scale) * factor * math.sqrt(float(np.einsum("i,i->", Ph, Ph)))
    radius = cfg.trust_radius * max(math.sqrt(float(np.einsum("i,i->", w, w))), 1.0)
    if norm > radius:
        factor *= radius / norm
    return factor


def update_eq21_covariance(
    w: np.ndarray,
    P: np.ndarray,
    e_y: float,
    psi_y: np.ndarray,
    e_z: float,
    psi_z: np.ndarray,
    eta_y: float = 1.0,
    eta_z: float = 0.0,
    config: LearningConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (21) written on P itself, as the paper does; a reference for tests only.

    Same guards as :func:`update_eq21`; returns (w, P) without any finiteness check.
    This form loses positive definiteness under round-off (module docstring).
    """
    cfg = config or _DEFAULT
    P = np.array(P, dtype=float) / cfg.forgetting
    if cfg.weighted_hessian:
        psi_y, psi_z = math.sqrt(eta_y) * psi_y, math.sqrt(eta_z) * psi_z
        g = math.sqrt(eta_y) * e_y * psi_y + math.sqrt(eta_z) * e_z * psi_z
    else:
        g = eta_y * e_y * psi_y + eta_z * e_z * psi_z
    Pp = P @ psi_y
    M = P - np.outer(Pp, Pp) / (1.0 + psi_y @ Pp)
    Mp = M @ psi_z
    P = M - np.outer(Mp, Mp) / (1.0 + psi_z @ Mp)
    step = P @ g
    norm = float(np.linalg.norm(step))
    if norm > cfg.step_max:
        step *= cfg.step_max / norm
    trace = float(np.trace(P))
    if trace > cfg.trace_max:
        P *= cfg.trace_max / trace
    return w - step, P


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


def initial_factor(n_weights: int, config: LearningConfig | None = None) -> np.ndarray:
    """S0 = sqrt(p0) * I, the factor of P0 = p0 * I."""
    return math.sqrt((config or _DEFAULT).p0) * np.eye(n_weights)


def initial_p(n_weights: int, config: LearningConfig | None = None) -> np.ndarray:
    """P0 = p0 * I."""
    return (config or _DEFAULT).p0 * np.eye(n_weights)


def p_from_factor(S: np.ndarray) -> np.ndarray:
    """P = S S^T, exactly symmetric (for saving, diagnostics and tests)."""
    P: np.ndarray = np.einsum("ik,jk->ij", S, S)
    sym: np.ndarray = (P + P.T) * 0.5
    return sym


def factor_from_p(P: np.ndarray) -> np.ndarray:
    """A factor S with S S^T = P, for a P read from a file or given by a caller.

    The Cholesky factor when P is positive definite; otherwise (a P that round-off made
    slightly indefinite, as the covariance form could) the symmetric square root with
    negative eigenvalues set to zero, the nearest positive semi-definite P.

    Raises:
        ControlConfigError: P is not a finite square matrix, or not symmetric to 1e-8
            relative, or has an eigenvalue below -1e-8 * its largest (not a P at all).
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or not np.all(np.isfinite(P)):
        raise ControlConfigError("P must be a finite square matrix")
    scale = float(np.abs(P).max()) if P.size else 0.0
    if not np.allclose(P, P.T, rtol=0.0, atol=1e-8 * max(scale, 1e-300)):
        raise ControlConfigError("P must be symmetric")
    try:
        L: np.ndarray = np.linalg.cholesky(P)
        return L
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh((P + P.T) * 0.5)
        if vals.min() < -1e-8 * max(vals.max(), 1e-300):
            raise ControlConfigError(
                f"P must be positive semi-definite (smallest eigenvalue {vals.min():.3g})"
            ) from None
        root: np.ndarray = vecs * np.sqrt(np.clip(vals, 0.0, None))
        return root


_DEFAULT = LearningConfig(law="paper")  #: the functions' default: eq. (21) as written
