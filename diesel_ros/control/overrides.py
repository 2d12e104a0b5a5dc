"""NN_U's learning options as controller parameters: one mapping for compare and sweep.

``diesel-ros compare`` and ``diesel-ros sweep`` both let a user change NN_U's learning law,
its opacity smoothing and its recurrent gradient without writing a parameter file. The
options name the fields of :class:`.LearningConfig` and :class:`.NetworkConfig`; this is
the one place that turns them into the node's parameter names and checks them, so a new
option is added here once.
"""

from __future__ import annotations

from .learning import LearningConfig
from .network import NetworkConfig


def nn_u_overrides(law: str = "", opacity_smoothing: float | None = None,
                   recurrent_cap: float | None = None) -> dict[str, object]:
    """The controller parameters these options set ("" / None: the controller's default).

    Raises:
        ControlConfigError: a value the configuration classes refuse (the same check
            the controller node makes).
    """
    params: dict[str, object] = {}
    if law:
        params["learning.law"] = law
    if opacity_smoothing is not None:
        params["network.opacity_smoothing"] = float(opacity_smoothing)
    if recurrent_cap is not None:
        params["learning.recurrent_cap"] = float(recurrent_cap)
    nn_u_settings(params)  # refuse a bad value here, not in a worker process
    return params


def nn_u_settings(params: dict[str, object]) -> dict[str, object]:
    """What NN_U runs with under ``params``: law, opacity smoothing, recurrent cap."""
    learning = LearningConfig(**{name: params[f"learning.{name}"]  # type: ignore[arg-type]
                                 for name in ("law", "recurrent_cap")
                                 if f"learning.{name}" in params})
    network = NetworkConfig(**{name: params[f"network.{name}"]  # type: ignore[arg-type]
                               for name in ("opacity_smoothing",)
                               if f"network.{name}" in params})
    return {"law": learning.law, "opacity_smoothing": network.opacity_smoothing,
            "recurrent_cap": learning.recurrent_cap}
