"""Would screening the restarts of an NNOE fit keep the start a full run keeps?

``NNOE(..., screen_iter=k)`` gives every start its NARX fit and k output-error LM steps
and finishes only the one of lowest criterion. This study measures what that costs on
the fit-search systems (:mod:`.fit_search`, their hand-picked grids, two seeds each):
every start is run to 100 steps, its criterion read after each step
(:class:`~diesel_ros.nnsysid.marquardt.Marquardt` stops and resumes bit for bit, so this
is the very run a screened fit would make), and each rule is scored offline:

- ``screen{k}``: keep the start of lowest criterion after k steps;
- ``abandon{k}x{m}``: drop the starts whose criterion after k steps is more than m times
  the best one's, finish the others and keep the best of them (early abandoning).

Per rule, over all fits: how often it keeps the start of lowest final criterion, the
geometric mean and the largest ratio of the criterion it keeps to that lowest one, and
its work (LM steps, early stops counted) as a fraction of finishing every start; for 3
starts (the library's default restarts) and 5 (the most a fit search's final fit makes).
About 5 minutes on 2 cores (``python -m diesel_ros.benchmarks.screening``); the figures
are quoted in docs/IDENTIFY_ANY_SYSTEM.md ("Speed"); not part of ``make bench``.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np

from diesel_ros.benchmarks.fit_search import SYSTEMS

STEPS = 100


def trajectories(n_starts: int = 5, seeds: tuple[int, ...] = (0, 1)) -> list[list[list[float]]]:
    """Per fit (system x grid structure x seed), per start, the criterion after each step."""
    from diesel_ros.nnsysid import NNOE, mlp
    from diesel_ros.nnsysid.marquardt import Marquardt, marquardt

    fits = []
    for build, n_fit, _, orders, hidden in SYSTEMS.values():
        u, y, _ = build(n_fit, 1)
        for na, nb, nk in orders:
            for h in hidden:
                for seed in seeds:
                    model = NNOE(na, [nb], [nk], h, seed=seed)
                    oe, narx, _ = model.training_problems(model.check_segments([(u, y)]))
                    starts = []
                    for r in range(n_starts):
                        rng = np.random.default_rng([seed, r])
                        theta = mlp.init_params(rng, model.n_regressors, h)
                        theta = marquardt(narx, theta, max_iter=model.narx_iter).theta
                        lm = Marquardt(oe.fork(), theta, rel_tol=model.rel_tol)
                        starts.append([lm.run(k).criterion for k in range(STEPS + 1)])
                    fits.append(starts)
    return fits


def _steps_taken(crit: list[float]) -> int:
    """Steps a start took before it stopped early (its criterion constant after)."""
    for k in range(1, STEPS + 1):
        if all(c == crit[k] for c in crit[k:]):
            return k
    return STEPS


def score(fits: list[list[list[float]]], n_starts: int, k: int,
          margin: float | None) -> dict[str, Any]:
    """One rule over ``fits``: screen at step k (``margin`` None) or abandon at k x margin."""
    kept_best, ratios, work, full = 0, [], 0, 0
    for all_starts in fits:
        starts = all_starts[:n_starts]
        final = [c[STEPS] for c in starts]
        best = int(np.argmin(final))
        at_k = [c[k] for c in starts]
        if margin is None:
            going_on = [int(np.argmin(at_k))]
        else:
            going_on = [i for i, c in enumerate(at_k) if c <= margin * min(at_k)]
        kept = min(going_on, key=lambda i: final[i])
        kept_best += kept == best
        ratios.append(final[kept] / final[best])
        taken = [_steps_taken(c) for c in starts]
        work += sum(t if i in going_on else min(t, k) for i, t in enumerate(taken))
        full += sum(taken)
    return {"keeps_the_best": f"{kept_best}/{len(fits)}",
            "criterion_ratio_gmean": math.exp(float(np.mean(np.log(ratios)))),
            "criterion_ratio_max": max(ratios), "work": work / full}


def main() -> None:
    """Print every rule's score for 3 and 5 starts, one JSON object."""
    fits = trajectories(5)
    out: dict[str, Any] = {"fits": len(fits)}
    for n_starts in (3, 5):
        rules: dict[str, Any] = {}
        for k in (10, 20, 30, 50):
            rules[f"screen{k}"] = score(fits, n_starts, k, None)
            rules[f"abandon{k}x2"] = score(fits, n_starts, k, 2.0)
        out[f"{n_starts}_starts"] = rules
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    if len(sys.argv) > 1:
        raise SystemExit("usage: python -m diesel_ros.benchmarks.screening")
    main()
