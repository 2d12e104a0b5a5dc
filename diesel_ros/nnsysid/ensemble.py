"""Several trained starts of one NNOE structure as one network whose output is their mean.

Starts of one structure fitted to the same record end in different minima that fit the
record about equally well and free-run differently off it (on the fit-search Duffing
record, ten starts of na = nb = 3, 6 units reached the noise level on the training
record and free-ran at 0.006 to 0.036 on fresh data). The mean of their outputs varies
less than any one of them. Because the starts share the regressor layout and the
scaling (one structure fitted on the same records), the mean of K one-hidden-layer
networks *is* one network: their K x H hidden units side by side, each output weight
divided by K, the output biases averaged. Fed its own (mean) past outputs in the free
run, it is an ordinary :class:`~.nnoe.NNOE` of K H units: saved, loaded, simulated and
retrained like any other, nothing new in the model file.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import mlp
from .errors import IdentificationError
from .fpe import fpe
from .nnoe import NNOE
from .segments import Segment


def merge_weights(thetas: Sequence[np.ndarray], n_inputs: int, hidden: int) -> np.ndarray:
    """The weights of one network of ``len(thetas) * hidden`` units computing their mean.

    Raises:
        IdentificationError: no weights to merge.
    """
    if not thetas:
        raise IdentificationError("no networks to merge")
    k = len(thetas)
    parts = [mlp.unpack(np.asarray(t, dtype=float), n_inputs, hidden) for t in thetas]
    W1 = np.vstack([w1 for w1, _ in parts])
    w2 = np.concatenate([*(w[:-1] / k for _, w in parts), [np.mean([w[-1] for _, w in parts])]])
    return np.concatenate([W1.ravel(), w2])


def merge_starts(net: NNOE, segments: Sequence[Segment], tolerance: float) -> NNOE:
    """The mean of ``net``'s starts whose criterion is within ``tolerance`` of the best.

    ``net`` is fitted (``start_weights_``, ``start_criteria_``); a start of clearly higher
    criterion sits in a worse minimum of the training record and would add its bias to
    the mean, so it is left out. With one start kept, ``net`` itself is returned. The
    merged network gets the training statistics a fit sets (:func:`training_statistics`)
    and ``merged_starts_`` (how many starts it averages).
    """
    crit = np.asarray(net.start_criteria_, dtype=float)
    keep = [t for t, c in zip(net.start_weights_, crit, strict=True)
            if c <= crit.min() * (1.0 + tolerance)]
    if len(keep) <= 1:
        net.merged_starts_ = 1
        return net
    h = int(net.hidden)
    merged = NNOE(net.na, list(net.nb), list(net.nk), h * len(keep),
                  weight_decay=net.weight_decay, seed=net.seed, restarts=1)
    merged.set_weights(merge_weights(keep, net.n_regressors, h), net.scaling_)
    training_statistics(merged, segments)
    merged.merged_starts_ = len(keep)
    return merged


def training_statistics(net: NNOE, segments: Sequence[Segment]) -> None:
    """Give a merged network the statistics a fit sets (``mse_``, ``fpe_``, ...).

    The MSE is the free-run error on ``segments`` after each record's first ``max_lag``
    outputs, as a fit's criterion counts it; FPE counts every weight of the merged
    network (an upper bound: the starts were not fitted jointly).
    """
    L = net.max_lag
    e = np.concatenate([y[L:] - net.simulate(u, y[:L])[L:] for u, y in segments if len(y) > L])
    net.mse_ = float(e @ e / e.size)
    net.n_samples_ = int(e.size)
    net.p_eff_ = float(net.n_params)
    net.fpe_ = fpe(net.mse_, e.size, net.n_params)
    net.criterion_ = 0.5 * net.mse_ / float(net.scaling_["y_std"]) ** 2
