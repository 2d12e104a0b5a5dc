"""Nonlinear model predictive control on the identified model (CasADi: SQP or IPOPT).

The controller a control engineer would reach for next to the paper's NN_U: at every
sample k it plans the pump positions T(k) .. T(k+H-1) through the same identified model
NN_U learns through (:mod:`.nmpc_model`), applies T(k) and plans again at k+1. With
R_hat, Op_hat the model's predictions from the measured history, the plan solves

    min  sum_{j=1..H} ((R_ref(k+j) - R_hat(k+j)) / 500)^2
         + w_Op sum_{j=d..H} (s_j / 10)^2 + rho sum_{j=0..H-1} (T(k+j) - T(k+j-1))^2
    s.t. 0 <= T(k+j) <= 1,  Op_hat(k+j) - Op_ref(k+j) <= s_j,  s_j >= 0,

a soft opacity constraint: the slack s_j is the excess over Op_ref, penalised with the
``opacity_weight`` w_Op (the knob that plays eta_Op's part; the errors are scaled by the
same 500 rpm and 10 % as NN_U's criterion). Op(k+1) .. Op(k+d-1) are already decided by
past pump positions, so only j >= d carries a slack. The references are what the nodes
publish and NN_U gets: the previews R_ref(k+1) and Op_ref(k+d), each held over the rest
of the horizon (no knowledge of the profile's future beyond them).

Each sample the solver starts from the previous plan shifted by one sample and, when
``second_start`` is on, for a horizon after a reference step also from the steady-state
feedforward T_ss(R_ref) held over the horizon; the better successful solution wins. The
shifted start alone falls into a local minimum with a full-travel pulse of T at times, the
feedforward start does not; at the sample of the step itself the shifted plan was made for
the old reference, and the SQP starts from the feedforward alone there (see
:meth:`NmpcController._starts`). A start that runs out of
iterations still yields a plan inside the bounds; it is used (and counted as ``inexact``)
when its exact cost, the slack being the predicted excess, is below its starting plan's. A
failed solve (solver status, non-finite result, no improvement) is counted and logged, and
the previous plan shifted by one sample is applied instead: the command is always finite
and inside [0, 1].

Solvers (``solver``): ``sqp``, the default, is CasADi's SQP method with the exact Hessian
(its negative curvature clipped, ``eigen-clip``) and a dense QP solver (``qp_solver``:
daqp, the default, qrqp, qpoases or osqp); ``ipopt`` is the interior-point route of the
first version (exact Hessian, MUMPS), kept as the fallback and the reference. With
``codegen`` the problem's functions are compiled once with gcc and cached
(:mod:`.nmpc_codegen`); without a compiler the SX functions are used (same results).

The budget of a sample is counted in iterations (``max_iter`` per start), so a run gives
the same result on a quiet and on a busy machine. Only where a wall clock is waiting
(``max_solve_time`` set: the node in real time) is a slower sample replaced by the shifted
plan, and IPOPT told to stop at that time.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from . import nmpc_codegen
from .errors import ControlConfigError, ControlInputError
from .nmpc_model import PUMP, ModelLayout, predict_symbolic, steady_speed_table

_LOG = logging.getLogger(__name__)
#: (model fingerprint, config's solver fields) -> built solvers
_BUILT: dict[tuple[Any, ...], tuple[dict[bool, Any], Any, np.ndarray, np.ndarray, str]] = {}
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
SOLVERS = ("sqp", "ipopt")  #: NmpcConfig.solver
QP_SOLVERS = ("daqp", "qrqp", "qpoases", "osqp")  #: NmpcConfig.qp_solver (sqp only)
SPEED_SCALE = 500.0  #: rpm, as NN_U's criterion
#: a reference move larger than this in one sample is a step: the feedforward start is
#: tried for a horizon after it (a ramp's small moves keep the shifted plan good)
STEP_RPM = 50.0
OPACITY_SCALE = 10.0  #: %, as NN_U's criterion


@dataclass(frozen=True)
class NmpcConfig:
    """Horizon, weights and solver limits of the NMPC.

    ``horizon`` H (samples) must exceed the model's delay d so that the opacity
    constraint bites at all; d + 6 covers the speed response of one step at Ts = 0.1 s.
    ``max_iter`` is the budget of one start in solver iterations. ``max_solve_time`` (s)
    is a wall-clock budget of one sample, both starts together, for real time only: None
    (the default) means none, so that nothing but the inputs decides the result.
    """

    horizon: int = 10
    opacity_weight: float = 10.0
    rate_weight: float = 0.05
    max_iter: int = 50
    max_solve_time: float | None = None
    second_start: bool = True
    init_command: float = 0.3  #: T before the first plan (the engine's start)
    solver: str = "sqp"  #: "sqp" or "ipopt" (module docstring)
    qp_solver: str = "daqp"  #: the SQP's QP solver: daqp, qrqp, qpoases or osqp
    codegen: bool = True  #: compile the problem's functions with gcc (cached)

    def __post_init__(self) -> None:
        if int(self.horizon) != self.horizon or not 2 <= self.horizon <= 200:
            raise ControlConfigError(f"horizon must be an integer in 2..200, got {self.horizon}")
        for name in ("opacity_weight", "rate_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ControlConfigError(f"{name} must be finite and >= 0, got {v!r}")
        t = self.max_solve_time
        if t is not None and not (math.isfinite(t) and t > 0):
            raise ControlConfigError(f"max_solve_time must be > 0 s or None, got {t}")
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ControlConfigError(f"max_iter must be a positive integer, got {self.max_iter}")
        if not 0.0 <= self.init_command <= 1.0:
            raise ControlConfigError(f"init_command must lie in [0, 1], got {self.init_command}")
        if self.solver not in SOLVERS:
            raise ControlConfigError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.qp_solver not in QP_SOLVERS:
            raise ControlConfigError(
                f"qp_solver must be one of {QP_SOLVERS}, got {self.qp_solver!r}")

    @property
    def route(self) -> str:
        """e.g. ``sqp-daqp-codegen``: the solver route, as the benchmark names it."""
        parts = [self.solver] + ([self.qp_solver] if self.solver == "sqp" else [])
        return "-".join([*parts, "codegen" if self.codegen else "sx"])


@dataclass(frozen=True)
class NmpcStep:
    """What one sample did: the command, the solve, and what the plan predicts."""

    command: float
    solve_ms: float  #: wall time of the solves of this sample, ms
    status: str  #: the solver's status of the solution used, or why the fallback was taken
    fallback: bool  #: True when the shifted previous plan was applied
    start: str  #: "shifted" or "feedforward": the start whose solution was used
    cost: float  #: objective of the plan used (nan on a fallback)
    opacity_predicted: float  #: Op_hat(k+d) of the plan used, %


class NmpcController:
    """Receding-horizon control of the pump position on an identified Diesel model.

    Args:
        model: a ``DieselEngineModel``-like object (see :mod:`.nmpc_model`).
        config: horizon, weights and solver limits (default :class:`NmpcConfig`).
    """

    def __init__(self, model: Any, config: NmpcConfig | None = None):
        self.config = config or NmpcConfig()
        self.layout = ModelLayout(model)
        self.delay = self.layout.delay
        H = int(self.config.horizon)
        if self.delay >= H:
            raise ControlConfigError(f"horizon {H} must exceed the model's delay d = {self.delay}")
        self.horizon = H
        self.opacity_weight = self.config.opacity_weight
        self._n_slack = H - self.delay + 1
        self._solvers, self._cost, self._ss_speed, self._ss_pump, self.route = self._built()
        self.inexact = 0  #: plans taken from a solve out of iterations (see _solve_from)
        #: wall time of each sample's solves, ms: what real time sees
        self.solve_ms: deque[float] = deque(maxlen=100_000)
        #: CPU time of the same, ms: the solver's own cost, whatever else the machine runs
        self.solve_cpu_ms: deque[float] = deque(maxlen=100_000)
        self.failures = 0
        self.slow = 0
        self.reset()

    # -- construction ------------------------------------------------------------------
    def _built(self) -> tuple[dict[bool, Any], Any, np.ndarray, np.ndarray, str]:
        """Solvers, cost function and feedforward table, built once per model and config.

        Building them takes about a second (the CasADi graphs, the solver's setup, the
        steady states; a first compile much longer, see :mod:`.nmpc_codegen`); a loop
        that starts many runs in one process (``diesel-ros compare``) reuses them. CasADi
        Functions keep no state between calls, so sharing is safe.
        """
        c = self.config
        key = (self.layout.fingerprint(), self.horizon, c.rate_weight, c.max_iter,
               c.max_solve_time, c.solver, c.qp_solver, c.codegen)
        if key not in _BUILT:
            # w_Op = 0 gets a solver without the opacity rows: an unpenalised slack makes
            # the constrained problem degenerate (many more iterations, same plan)
            built = {flag: self._build_solver(flag) for flag in (True, False)}
            solvers = {flag: solver for flag, (solver, _) in built.items()}
            # the route in use: "-sx" where the compiled functions were asked for but
            # could not be had (no compiler), so a benchmark never misnames what it ran
            route = c.route if all(ok for _, ok in built.values()) else (
                c.route.replace("codegen", "sx"))
            grid, speeds = steady_speed_table(self.layout)
            order = np.argsort(speeds)
            if len(_BUILT) >= 8:
                _BUILT.pop(next(iter(_BUILT)))
            _BUILT[key] = (solvers, self._build_cost(), speeds[order], grid[order], route)
        return _BUILT[key]

    def _objective(self, plan: Any, slack: Any | None, p: Any) -> tuple[Any, Any]:
        """(cost, opacity rows) of the plan; ``slack`` None: the exact excess as slack.

        ``p`` is the parameter vector: history, R_ref over the horizon, Op_ref from k+d,
        w_Op (laid out by :meth:`_parameters`).
        """
        lay, d, H, n_slack = self.layout, self.delay, self.horizon, self._n_slack
        hist = p[:lay.n_history]
        r_ref = p[lay.n_history:lay.n_history + H]
        op_ref = p[lay.n_history + H:lay.n_history + H + n_slack]
        w_op = p[-1]
        pred = predict_symbolic(lay, hist, plan, H)
        speed, op_hat = ca.vertcat(*pred["speed"]), ca.vertcat(*pred["opacity"])
        excess = op_hat[d - 1:] - op_ref
        s = ca.fmax(excess, 0.0) if slack is None else slack
        rate = plan - ca.vertcat(hist[len(lay.outputs) * lay.depth], plan[:-1])  # T(-1) first
        cost = (ca.sumsqr((r_ref - speed) / SPEED_SCALE) + w_op * ca.sumsqr(s / OPACITY_SCALE)
                + self.config.rate_weight * ca.sumsqr(rate))
        return cost, excess - s

    def _build_solver(self, opacity: bool) -> tuple[Any, bool]:
        """(solver, compiled) over x = [T(0..H-1), s_d..s_H], p = history, references, w_Op.

        ``compiled`` is False where ``codegen`` is off or the compiled functions could
        not be had (the SX solver is returned then: same results, slower).

        Without ``opacity`` the slacks only carry their own cost (they stay at 0) and
        there is no constraint: the tracking problem of w_Op = 0.
        """
        plan = ca.SX.sym("T", self.horizon)
        slack = ca.SX.sym("s", self._n_slack)
        p = ca.SX.sym("p", self.layout.n_history + self.horizon + self._n_slack + 1)
        if opacity:
            cost, g = self._objective(plan, slack, p)
        else:
            cost, _ = self._objective(plan, ca.SX.zeros(self._n_slack), p)
            cost, g = cost + ca.sumsqr(slack), ca.SX(0, 1)
        nlp = {"x": ca.vertcat(plan, slack), "p": p, "f": cost, "g": g}
        plugin, opts = (("ipopt", self._ipopt_options(opacity)) if self.config.solver == "ipopt"
                        else ("sqpmethod", self._sqp_options()))
        solver = ca.nlpsol("nmpc", plugin, nlp, opts)
        if not self.config.codegen:
            return solver, False
        return nmpc_codegen.load("nmpc", plugin, solver, opts)

    def _sqp_options(self) -> dict[str, Any]:
        """SQP options: exact Hessian, eigen-clipped, and a line search of up to 10 steps.

        Clipping the Hessian's negative eigenvalues keeps each QP convex; the default
        line search of 3 steps leaves a few solves after a reference step cycling until
        ``max_iter``.
        """
        qp = self.config.qp_solver
        qp_opts: dict[str, Any] = {"error_on_fail": False}
        if qp == "qrqp":
            qp_opts.update(print_iter=False, print_header=False, print_info=False)
        elif qp == "qpoases":
            qp_opts.update(printLevel="none")
        elif qp == "osqp":
            # no polish: it prints a line per solve, and the tolerances suffice here
            qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9,
                               "max_iter": 20000, "polish": False}
        return {"print_time": False, "print_header": False, "print_iteration": False,
                "print_status": False, "error_on_fail": False,
                "qpsol": qp, "qpsol_options": qp_opts, "convexify_strategy": "eigen-clip",
                "max_iter_ls": 10, "max_iter": int(self.config.max_iter),
                "tol_pr": 1e-8, "tol_du": 1e-6}

    def _ipopt_options(self, opacity: bool) -> dict[str, Any]:
        """IPOPT as in the first version; its wall-clock stop only where real time waits."""
        opts: dict[str, Any] = {
            "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": int(self.config.max_iter), "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-4}
        if self.config.max_solve_time is not None:
            opts["ipopt.max_wall_time"] = float(self.config.max_solve_time)
        if not opacity:
            # tracking alone: the starts are near the optimum, and a small barrier and
            # bound push keep IPOPT from first walking away from them (p99 30 -> 16 ms
            # on the Fig. 11 steps); with the opacity rows they cost iterations instead
            opts.update({"ipopt.mu_init": 1e-3, "ipopt.warm_start_init_point": "yes",
                         "ipopt.warm_start_bound_push": 1e-6,
                         "ipopt.warm_start_mult_bound_push": 1e-6})
        return opts

    def _build_cost(self) -> Any:
        """The exact objective of a plan (slack = the predicted excess), for vetting."""
        plan = ca.SX.sym("T", self.horizon)
        p = ca.SX.sym("p", self.layout.n_history + self.horizon + self._n_slack + 1)
        return ca.Function("cost", [plan, p], [self._objective(plan, None, p)[0]])

    # -- state -------------------------------------------------------------------------
    @property
    def opacity_weight(self) -> float:
        """w_Op, settable between samples (the node's live parameter)."""
        return self._w_op

    @opacity_weight.setter
    def opacity_weight(self, value: float) -> None:
        v = float(value)
        if not (math.isfinite(v) and v >= 0):
            raise ControlConfigError(f"opacity_weight must be finite and >= 0, got {value!r}")
        self._w_op = v

    def reset(self) -> None:
        """Start a new run: forget the histories, the previews and the previous plan."""
        depth = self.layout.depth + 1
        self._hist: dict[str, deque[float]] = {
            s: deque(maxlen=depth) for s in (*self.layout.outputs, PUMP)}
        self._op_ahead = 0.0
        self._r_last: float | None = None
        self._since_change = 0
        self._plan: np.ndarray | None = None
        self._slack: np.ndarray | None = None
        self.command = float(self.config.init_command)
        self.last: NmpcStep | None = None

    def steady_pump(self, speed_rpm: float) -> float:
        """T_ss(R): the model's steady-state pump position for a speed (interpolated)."""
        return float(np.interp(speed_rpm, self._ss_speed, self._ss_pump))

    # -- one sample --------------------------------------------------------------------
    def step(self, outputs: dict[str, float], speed_ref_next: float,
             opacity_ref_ahead: float) -> NmpcStep:
        """T(k) from the outputs at k and the previews R_ref(k+1), Op_ref(k+d).

        Args:
            outputs: measured R(k), P(k), airflow(k), Op(k) by signal name (those the
                model's sub-models produce are needed).
            speed_ref_next: R_ref(k+1), rpm.
            opacity_ref_ahead: Op_ref(k+d), %.

        Raises:
            ControlInputError: a needed output or a reference is missing or not finite.
        """
        self._record(outputs, speed_ref_next, opacity_ref_ahead)
        params = self._parameters(speed_ref_next)
        started, cpu = time.perf_counter(), time.thread_time()
        best = self._solve_starts(params, speed_ref_next)
        elapsed = time.perf_counter() - started
        self.solve_ms.append(1e3 * elapsed)
        self.solve_cpu_ms.append(1e3 * (time.thread_time() - cpu))
        step = self._apply(best, elapsed)
        self._hist[PUMP].append(step.command)
        self.last = step
        return step

    def applied(self, command: float) -> None:
        """Record that the plant got ``command`` at this sample instead of the NMPC's own.

        For a shadow NMPC that labels another controller's states (imitation learning,
        :mod:`.pretraining`): after :meth:`step` at sample k, the T(k) in the history
        (and so the model's predictions from k+1 on) is the command actually applied.
        The previous plan is kept as the next warm start.

        Raises:
            ControlInputError: no sample was stepped yet, or ``command`` is not a finite
                number in [0, 1].
        """
        c = float(command)
        if not (math.isfinite(c) and 0.0 <= c <= 1.0):
            raise ControlInputError(f"applied command must lie in [0, 1], got {command!r}")
        if self.last is None:
            raise ControlInputError("applied() before the first step()")
        self._hist[PUMP][-1] = c
        self.command = c

    def _record(self, outputs: dict[str, float], r_next: float, op_ahead: float) -> None:
        for name in self.layout.outputs:
            v = outputs.get(name)
            if v is None or not math.isfinite(v):
                raise ControlInputError(f"{name} is missing or not a finite number: {v!r}")
        for name, v in (("speed_ref", r_next), ("opacity_ref", op_ahead)):
            if not math.isfinite(v):
                raise ControlInputError(f"{name} is not a finite number: {v!r}")
        if not self._hist["speed"]:
            self._hist[PUMP].append(self.command)
        for name in self.layout.outputs:
            self._hist[name].append(float(outputs[name]))
        self._op_ahead = float(op_ahead)

    def _value(self, signal: str, t: int) -> float:
        buf = self._hist[signal]
        back = -t if signal != PUMP else -1 - t
        return buf[-1 - back] if back < len(buf) else buf[0]

    def _parameters(self, r_next: float) -> np.ndarray:
        # the slacks start at k+d: the newest preview Op_ref(k+d), held beyond it
        op_ref = np.full(self._n_slack, self._op_ahead)
        hist = self.layout.history_vector(self._value)
        return np.concatenate([hist, np.full(self.horizon, r_next), op_ref, [self._w_op]])

    def _starts(self, r_next: float) -> tuple[list[tuple[str, np.ndarray]], np.ndarray]:
        """The starts to try first, and the feedforward plan T_ss(R_ref(k+1)).

        The shifted previous plan is tried, and the feedforward too while a step of the
        reference (``STEP_RPM``) lies less than a horizon back (where the shifted plan's
        local minima live) or when there is no plan yet. At the sample of the step the
        shifted plan is the old reference's; the SQP converges from it to a full-travel
        pulse where IPOPT runs out of iterations and the feedforward's plan wins, so the
        SQP (with ``second_start``) starts from the feedforward alone there and the two
        routes follow the same branch.
        """
        H, starts = self.horizon, []
        if self._r_last is None or abs(r_next - self._r_last) > STEP_RPM:
            self._since_change = 0
        else:
            self._since_change += 1
        self._r_last = r_next
        feedforward = np.full(H, self.steady_pump(r_next))
        second = self.config.second_start
        at_step = second and self._since_change == 0 and self.config.solver == "sqp"
        if self._plan is not None and not at_step:
            starts.append(("shifted", np.append(self._plan[1:], self._plan[-1])))
        if (second and self._since_change < H) or not starts:
            starts.append(("feedforward", feedforward))
        return starts, feedforward

    def _solve_starts(self, params: np.ndarray, r_next: float
                      ) -> tuple[str, str, np.ndarray, float] | None:
        """(start, status, x, cost) of the best successful start, or None; no exceptions.

        When every start tried fails, the start not tried (feedforward, or the shifted
        plan at a step) gets its chance too.
        """
        best: tuple[str, str, np.ndarray, float] | None = None
        starts, feedforward = self._starts(r_next)
        self._last_status = "no start"
        for name, plan0 in starts:
            best = self._better(best, self._solve_from(name, plan0, params))
        tried = {name for name, _ in starts}
        if best is None and "feedforward" not in tried:
            best = self._solve_from("feedforward", feedforward, params)
        elif best is None and "shifted" not in tried and self._plan is not None:
            shifted = np.append(self._plan[1:], self._plan[-1])
            best = self._solve_from("shifted", shifted, params)
        return best

    @staticmethod
    def _better(a: tuple[str, str, np.ndarray, float] | None,
                b: tuple[str, str, np.ndarray, float] | None
                ) -> tuple[str, str, np.ndarray, float] | None:
        if a is None or (b is not None and b[3] < a[3]):
            return b
        return a

    def _solve_from(self, name: str, plan0: np.ndarray, params: np.ndarray
                    ) -> tuple[str, str, np.ndarray, float] | None:
        """One solve from ``plan0``; None unless it succeeded with finite values."""
        use_opacity = self._w_op > 0
        solver, ng = self._solvers[use_opacity], self._n_slack if use_opacity else 0
        x0 = np.concatenate([plan0, np.zeros(self._n_slack)])
        try:
            sol = solver(x0=x0, p=params, lbx=self._lbx, ubx=self._ubx,
                         lbg=np.full(ng, -np.inf), ubg=np.zeros(ng))
            status = str(solver.stats()["return_status"])
        except RuntimeError as exc:  # CasADi raises on evaluation errors
            self._last_status = f"error: {exc}"
            return None
        self._last_status = status
        x = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(x)):
            return None
        plan = np.clip(x[:self.horizon], 0.0, 1.0)
        cost = float(self._cost(plan, params))
        if status in _OK and math.isfinite(cost):
            return name, status, x, cost
        # Out of iterations, the iterate is still a plan inside the bounds (the slack
        # is recomputed as the exact excess): it is used when it improves on its start.
        if status == "Maximum_Iterations_Exceeded" and cost < float(self._cost(plan0, params)):
            return name, status, x, cost
        return None

    @property
    def _lbx(self) -> np.ndarray:
        return np.zeros(self.horizon + self._n_slack)

    @property
    def _ubx(self) -> np.ndarray:
        return np.concatenate([np.ones(self.horizon), np.full(self._n_slack, np.inf)])

    def _apply(self, best: tuple[str, str, np.ndarray, float] | None, elapsed: float
               ) -> NmpcStep:
        ms = 1e3 * elapsed
        budget = self.config.max_solve_time
        if best is not None and (budget is None or elapsed <= budget):
            start, status, x, cost = best
            self._plan = np.clip(x[: self.horizon], 0.0, 1.0)
            self._slack = x[self.horizon:]
            self.command = float(self._plan[0])
            self.inexact += status not in _OK
            op = float(self._predict_opacity_d())
            return NmpcStep(self.command, ms, status, False, start, cost, op)
        slow = best is not None or self._last_status == "Maximum_WallTime_Exceeded"
        why = f"slow solve ({ms:.1f} ms, {self._last_status})" if slow else self._last_status
        self.failures += not slow
        self.slow += slow
        _LOG.warning("NMPC fallback to the shifted plan: %s", why)
        if self._plan is not None:
            self._plan = np.append(self._plan[1:], self._plan[-1])
            self.command = float(self._plan[0])
        return NmpcStep(self.command, ms, why, True, "", math.nan, math.nan)

    def _predict_opacity_d(self) -> float:
        """Op_hat(k+d) of the current plan (numpy, for the diagnostics)."""
        return float(self.predict(self._plan)["opacity"][self.delay - 1])

    def predict(self, plan: np.ndarray | None) -> dict[str, np.ndarray]:
        """The model's predictions at k+1 .. k+H from the recorded history under ``plan``."""
        if not hasattr(self, "_predict"):
            hist = ca.SX.sym("h", self.layout.n_history)
            T = ca.SX.sym("T", self.horizon)
            pred = predict_symbolic(self.layout, hist, T, self.horizon)
            outs = [ca.vertcat(*pred[s]) for s in self.layout.outputs]
            self._predict = ca.Function("predict", [hist, T], outs)
        plan = np.full(self.horizon, self.command) if plan is None else plan
        res = self._predict(self.layout.history_vector(self._value), plan)
        return {s: np.asarray(r).ravel() for s, r in zip(self.layout.outputs, res, strict=True)}

    # -- closed-loop form ----------------------------------------------------------------
    def control(self, k: int, output: Any, profile: Any) -> float:
        """T(k) from a PlantOutput and a profile: reads R_ref(k+1) and Op_ref(k+d) only."""
        outputs = {s: float(getattr(output, s)) for s in self.layout.outputs}
        return self.step(outputs, profile.speed(k + 1), profile.opacity(k + self.delay)).command

    def solve_stats(self) -> dict[str, float]:
        """Median and p99 of the per-sample solve time (ms, wall and CPU), fallbacks."""
        ms = np.asarray(self.solve_ms, dtype=float)
        cpu = np.asarray(self.solve_cpu_ms, dtype=float)
        return {"solve_ms_median": float(np.median(ms)) if ms.size else math.nan,
                "solve_ms_p99": float(np.percentile(ms, 99)) if ms.size else math.nan,
                "solve_cpu_ms_median": float(np.median(cpu)) if cpu.size else math.nan,
                "solve_cpu_ms_p99": float(np.percentile(cpu, 99)) if cpu.size else math.nan,
                "samples": float(ms.size), "failures": float(self.failures),
                "slow": float(self.slow), "inexact": float(self.inexact),
                "horizon": float(self.horizon)}
