"""A deep simulation-error model trained with torch, beside the NNOE (``--kind deep``).

The network (:mod:`._subnet`) is an encoder from the last ``n_lag`` measured inputs and
outputs to a state, and a neural state-space model run freely from it. It is trained as
deepSI's SUBNET is: on many truncated sub-sequences of ``horizon`` samples, each started
by the encoder from the measurements before it, the loss being their free-run
(simulation) error, minimised with Adam on mini-batches. Every ``eval_every`` steps the
model is simulated freely over the held-out data (the same split as the NNOE selection)
and the weights of the lowest held-out RMSE are kept: early stopping on unseen data.

torch is imported only here, and only when a deep model is fitted or loaded, so nodes
and the NNOE commands never load it. CPU by default; CUDA when present (``device``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..nnsysid.errors import IdentificationError
from ..nnsysid.segments import Segment, scaling
from ..nnsysid.settings import Seeded
from ..progress import Report


@dataclass(frozen=True)
class DeepSettings(Seeded):
    """Structure and training of the deep model (defaults fit 15 000 samples in minutes).

    ``seed`` is the shared field of :class:`~diesel_ros.nnsysid.settings.Seeded`.
    """

    n_lag: int = 10
    nx: int = 8
    hidden: int = 64
    horizon: int = 60
    batch: int = 256
    lr: float = 3e-3
    max_steps: int = 3000
    max_seconds: float = 180.0
    eval_every: int = 100
    patience: int = 8
    device: str = "auto"

    def structure(self) -> dict[str, int]:
        """What the saved file needs to rebuild the network."""
        return {"n_lag": self.n_lag, "nx": self.nx, "hidden": self.hidden}


def _torch() -> Any:
    try:
        import torch
    except ImportError:  # the [deep] extra is not installed
        raise IdentificationError(
            "the deep model needs torch: pip install 'diesel_ros[deep]'"
        ) from None
    return torch


def pick_device(name: str = "auto") -> str:
    """``"cuda"`` when asked for or when ``auto`` finds a GPU, else ``"cpu"``."""
    torch = _torch()
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise IdentificationError("device 'cuda' asked for, but torch sees no CUDA device")
    if name not in ("cpu", "cuda"):
        raise IdentificationError(f"device must be auto, cpu or cuda, got {name!r}")
    return name


class DeepModel:
    """A trained SUBNET model with its normalisation; simulates like :meth:`NNOE.simulate`."""

    def __init__(
        self, n_u: int, settings: DeepSettings, scaling: dict[str, np.ndarray], device: str = "cpu"
    ) -> None:
        from ._subnet import Subnet

        torch = _torch()
        torch.manual_seed(settings.seed)
        self.settings, self.scaling, self.n_u = settings, scaling, n_u
        self.device = device
        self.net = Subnet(n_u, settings.n_lag, settings.nx, settings.hidden).to(device)
        self.history: list[dict[str, float]] = []

    @property
    def max_lag(self) -> int:
        """Measured outputs the simulation starts from (the encoder's window)."""
        return self.settings.n_lag

    def _normalise(
        self, u: np.ndarray, y: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        sc = self.scaling
        un = (u - sc["u_mean"]) / sc["u_std"]
        yn = None if y is None else (y - float(sc["y_mean"])) / float(sc["y_std"])
        return un, yn

    def simulate(self, u: np.ndarray, y0: np.ndarray | None = None) -> np.ndarray:
        """Free run over ``u`` (N x n_u), started from ``y0`` (the first n_lag outputs).

        Without ``y0`` the system is taken at rest before the record: inputs held at
        ``u[0]``, outputs at their training mean, and all N samples are predicted.
        """
        torch = _torch()
        u = np.asarray(u, dtype=float)
        L = self.max_lag
        if y0 is None:
            u_past = np.repeat(u[:1], L, axis=0)
            un_past, _ = self._normalise(u_past, None)
            yn_past, start = np.zeros(L), 0
        else:
            y0 = np.asarray(y0, dtype=float)[:L]
            if y0.shape[0] < L or u.shape[0] < L:
                raise IdentificationError(f"the deep model starts from {L} measured samples")
            un_past, yn_given = self._normalise(u[:L], y0)
            assert yn_given is not None
            yn_past, start = yn_given, L
        un, _ = self._normalise(u[start:], None)
        with torch.no_grad():
            f = {"dtype": torch.float32, "device": self.device}
            yn = self.net(torch.as_tensor(un_past[None], **f), torch.as_tensor(yn_past[None], **f),
                          torch.as_tensor(un[None], **f))[0].cpu().numpy().astype(float)
        out = yn * float(self.scaling["y_std"]) + float(self.scaling["y_mean"])
        return out if y0 is None else np.concatenate([y0, out])

    def tensors(self) -> dict[str, np.ndarray]:
        """The weights as named float arrays (for safetensors)."""
        return {k: v.detach().cpu().numpy().astype(np.float32)
                for k, v in self.net.state_dict().items()}

    def tensor_shapes(self) -> dict[str, tuple[int, ...]]:
        """Name and shape of every weight this structure has."""
        return {k: tuple(v.shape) for k, v in self.net.state_dict().items()}

    @staticmethod
    def structure_shapes(n_u: int, settings: DeepSettings) -> dict[str, tuple[int, ...]]:
        """:meth:`tensor_shapes` of a structure, without allocating its weights.

        The network is built on torch's meta device, so that a model file's structure
        (``hidden: 1000000000`` in a damaged model.json) is checked against the weights
        file before gigabytes are asked for.
        """
        from ._subnet import Subnet

        with _torch().device("meta"):
            net = Subnet(n_u, settings.n_lag, settings.nx, settings.hidden)
        return {k: tuple(v.shape) for k, v in net.state_dict().items()}

    def load_tensors(self, tensors: dict[str, np.ndarray]) -> None:
        """Install weights read from a file (shapes already checked)."""
        torch = _torch()
        state = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in tensors.items()}
        self.net.load_state_dict(state)


class _Windows:
    """Every sub-sequence start of the training records, drawn in random batches."""

    def __init__(self, model: DeepModel, segments: Sequence[Segment], horizon: int) -> None:
        torch = _torch()
        L = model.max_lag
        self.u, self.y, starts = [], [], []
        for i, (u, y) in enumerate(segments):
            un, yn = model._normalise(u, y)
            self.u.append(torch.as_tensor(un, dtype=torch.float32, device=model.device))
            self.y.append(torch.as_tensor(yn, dtype=torch.float32, device=model.device))
            starts += [(i, t) for t in range(L, len(y) - horizon + 1)]
        if not starts:
            raise IdentificationError(
                f"the training records are too short for the deep model: each needs at least "
                f"{L + horizon} samples (n_lag + horizon)"
            )
        self.starts = np.asarray(starts)
        self.L, self.T = L, horizon

    def batch(self, rng: np.random.Generator, size: int) -> tuple[Any, Any, Any, Any]:
        torch = _torch()
        pick = self.starts[rng.integers(0, len(self.starts), size)]
        up, yp, uf, yf = [], [], [], []
        for i, t in pick:
            up.append(self.u[i][t - self.L : t])
            yp.append(self.y[i][t - self.L : t])
            uf.append(self.u[i][t : t + self.T])
            yf.append(self.y[i][t : t + self.T])
        return torch.stack(up), torch.stack(yp), torch.stack(uf), torch.stack(yf)


def _heldout_rmse(model: DeepModel, held: Sequence[Segment], skip: int) -> float:
    """Free-run RMSE on the held-out records, counted after ``skip`` samples."""
    sse, n = 0.0, 0
    for u, y in held:
        start = max(skip, model.max_lag)
        if len(y) <= start:
            continue
        e = y[start:] - model.simulate(u, y)[start:]
        sse, n = sse + float(e @ e), n + e.size
    return math.sqrt(sse / n) if n else float("inf")


def fit_deep(
    train: Sequence[Segment],
    held: Sequence[Segment],
    settings: DeepSettings | None = None,
    skip: int = 0,
    progress: Report | None = None,
) -> tuple[DeepModel, dict[str, Any]]:
    """Train the deep model on ``train``, early-stopped on its free run over ``held``.

    Returns:
        The model with the weights of the lowest held-out RMSE, and the training report.
    """
    torch = _torch()
    settings = settings or DeepSettings()
    device = pick_device(settings.device)
    threads = torch.get_num_threads()
    if device == "cpu":
        # Batches of 256 through 64 units: a second thread gains little, and on busy
        # cores OpenMP threads waiting for each other stalled a step for seconds.
        torch.set_num_threads(1)
    try:
        return _train(train, held, settings, device, skip, progress or (lambda _msg: None))
    finally:
        torch.set_num_threads(threads)


def _train(
    train: Sequence[Segment], held: Sequence[Segment], settings: DeepSettings, device: str,
    skip: int, say: Report,
) -> tuple[DeepModel, dict[str, Any]]:
    """The Adam loop of :func:`fit_deep`, with early stopping and the time limit."""
    torch = _torch()
    started = time.perf_counter()
    n_u = train[0][0].shape[1]
    model = DeepModel(n_u, settings, scaling(train), device)
    windows = _Windows(model, train, settings.horizon)
    opt = torch.optim.Adam(model.net.parameters(), lr=settings.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=settings.max_steps)
    rng = np.random.default_rng(settings.seed)
    best, best_state, stale, step = float("inf"), model.tensors(), 0, 0
    for step in range(1, settings.max_steps + 1):
        up, yp, uf, yf = windows.batch(rng, settings.batch)
        loss = torch.mean((model.net(up, yp, uf) - yf) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        out_of_time = time.perf_counter() - started > settings.max_seconds
        if step % settings.eval_every and step != settings.max_steps and not out_of_time:
            continue
        rmse = _heldout_rmse(model, held, skip)
        elapsed = time.perf_counter() - started
        model.history.append({"step": step, "loss": float(loss.detach()), "heldout_rmse": rmse,
                              "seconds": round(elapsed, 1)})
        say(f"deep step {step}: training loss {float(loss.detach()):.4g}, held-out RMSE {rmse:.4g} "
            f"({elapsed:.0f} s)")
        if rmse < best:
            best, best_state, stale = rmse, model.tensors(), 0
        else:
            stale += 1
        if stale >= settings.patience or out_of_time:
            break
    model.load_tensors(best_state)
    report = {"heldout_rmse": best, "steps": step, "device": model.device,
              "seconds": round(time.perf_counter() - started, 2), "settings": asdict(settings),
              "history": model.history}
    return model, report
