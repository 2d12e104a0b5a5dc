"""Speed reference R_ref and opacity constraint Op_ref profiles (paper section 3.2).

A profile is a list of segments (holds, steps, ramps) between operating speeds, like the
accelerations of the paper's Figure 11, plus an opacity constraint. It is sampled once
at construction onto the k*Ts grid, so ``speed(k)`` and ``opacity(k)`` are O(1) for any
integer k, including k beyond the end or before the start (the first/last value holds):
the controller needs R_ref(k+1) and Op_ref(k+d) ahead of time.

Plain-data form (a dict, or the same as YAML)::

    sample_time: 0.1          # s
    initial_speed: 1000       # rpm, R_ref before the first segment
    segments:
      - {hold: 4}             # hold the current speed 4 s
      - {step: 1600, hold: 6} # jump to 1600 rpm, then hold 6 s
      - {ramp: 2000, duration: 2, hold: 4}  # linear ramp reaching 2000 rpm after 2 s
    opacity:
      limit: 1.0              # %, Op_ref outside transients
      transient_limit: 1.0    # %, Op_ref during transients (default: limit)
      transient_window: 2.0   # s after the reference stops rising still counted

Transient (used by the opacity constraint and by the transient speed metric): samples
where the speed reference rises, R_ref(k) > R_ref(k-1), plus the ``transient_window``
seconds after each of them. The window must cover the opacimeter delay and the boost
build-up (about 0.4 s + 0.7 s on the virtual engine), hence 2 s by default. The
paper's Op_ref is "defined such that the opacity is reduced during the transients": a
low limit, optionally lowered further in the transient windows.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


class ProfileError(ValueError):
    """A reference profile is malformed; the message names the segment and the field."""


_TOP_KEYS = {"sample_time", "initial_speed", "segments", "opacity"}
_OPACITY_KEYS = {"limit", "transient_limit", "transient_window"}
_SEGMENT_KEYS = {"hold", "step", "ramp", "duration"}
#: The longest profile, in samples (about 11.6 days at Ts = 0.1 s): a hold of 1e9 s, or a
#: sample time of 1e-300 s, would otherwise ask numpy for terabytes before any check.
MAX_SAMPLES = 10**7


@dataclass(frozen=True)
class Segment:
    """One piece of the speed reference: jump/ramp to ``target``, then hold ``hold`` s."""

    kind: str  #: "hold", "step" or "ramp"
    target: float | None  #: rpm (None for a plain hold)
    duration: float = 0.0  #: s, ramp duration (0 for steps and holds)
    hold: float = 0.0  #: s, hold after reaching target

    def as_dict(self) -> dict[str, float]:
        """The plain-data form this segment was (or could have been) written in."""
        if self.kind == "hold":
            return {"hold": self.hold}
        out: dict[str, float] = {self.kind: float(self.target or 0.0)}
        if self.kind == "ramp":
            out["duration"] = self.duration
        if self.hold:
            out["hold"] = self.hold
        return out


def _number(where: str, value: object, *, positive: bool = False,
            minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProfileError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ProfileError(f"{where}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise ProfileError(f"{where}: must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ProfileError(f"{where}: must be >= {minimum}, got {value!r}")
    return value


def _segment(i: int, raw: Any) -> Segment:
    where = f"segments[{i}]"
    if not isinstance(raw, Mapping):
        raise ProfileError(f"{where}: expected a mapping like {{step: 1600, hold: 5}}, got {raw!r}")
    unknown = set(raw) - _SEGMENT_KEYS
    if unknown:
        raise ProfileError(
            f"{where}: unknown keys {sorted(unknown)}; allowed {sorted(_SEGMENT_KEYS)}"
        )
    kinds = [k for k in ("step", "ramp") if k in raw]
    if len(kinds) > 1:
        raise ProfileError(f"{where}: a segment is either a step or a ramp, not both")
    hold = _number(f"{where}.hold", raw.get("hold", 0.0), minimum=0.0)
    if not kinds:
        if "duration" in raw:
            raise ProfileError(f"{where}: 'duration' belongs to a ramp")
        if "hold" not in raw:
            raise ProfileError(f"{where}: empty segment; use hold, step or ramp")
        return Segment("hold", None, 0.0, hold)
    kind = kinds[0]
    target = _number(f"{where}.{kind}", raw[kind], positive=True)
    if kind == "step":
        if "duration" in raw:
            raise ProfileError(f"{where}: a step has no 'duration' (use a ramp)")
        return Segment("step", target, 0.0, hold)
    if "duration" not in raw:
        raise ProfileError(f"{where}: a ramp needs 'duration' (s)")
    duration = _number(f"{where}.duration", raw["duration"], positive=True)
    return Segment("ramp", target, duration, hold)


def transient_mask(speed_ref: np.ndarray, window_samples: int) -> np.ndarray:
    """True where the reference rises, R_ref(k) > R_ref(k-1), and ``window_samples`` after."""
    ref = np.asarray(speed_ref, dtype=float)
    rising = np.zeros(ref.shape, dtype=bool)
    rising[1:] = ref[1:] > ref[:-1]
    mask = rising.copy()
    for j in range(1, min(int(window_samples), len(ref) - 1) + 1):
        mask[j:] |= rising[:-j]
    return mask


class ReferenceProfile:
    """R_ref(k) and Op_ref(k) on the sample grid; see the module docstring."""

    def __init__(
        self,
        segments: list[Segment],
        initial_speed: float,
        sample_time: float = 0.1,
        opacity_limit: float = 1.0,
        transient_opacity_limit: float | None = None,
        transient_window: float = 2.0,
    ):
        self.sample_time = _number("sample_time", sample_time, positive=True)
        self.initial_speed = _number("initial_speed", initial_speed, positive=True)
        self.opacity_limit = _number("opacity.limit", opacity_limit, minimum=0.0)
        self.transient_opacity_limit = (
            self.opacity_limit
            if transient_opacity_limit is None
            else _number("opacity.transient_limit", transient_opacity_limit, minimum=0.0)
        )
        self.transient_window = _number("opacity.transient_window", transient_window, minimum=0.0)
        if not segments:
            raise ProfileError("segments: at least one segment is needed")
        self.segments = list(segments)
        length = sum(s.duration + s.hold for s in self.segments) / self.sample_time
        if not length < MAX_SAMPLES:
            raise ProfileError(f"the profile is {length:.3g} samples long; at most {MAX_SAMPLES} "
                               f"({MAX_SAMPLES * self.sample_time:g} s at this sample_time)")
        self._speed = self._sample_speed()
        if len(self._speed) < 2:
            raise ProfileError("the profile is shorter than two samples")
        # capped at the profile's length, which it covers whole: 1e300 s / 1e-300 s is inf
        self.window_samples = round(min(self.transient_window / self.sample_time,
                                        len(self._speed)))
        self._transient = transient_mask(self._speed, self.window_samples)
        self._opacity = np.where(
            self._transient, self.transient_opacity_limit, self.opacity_limit
        )

    def _sample_speed(self) -> np.ndarray:
        """Sample the piecewise-linear R_ref(t) at t = k*Ts (segment lengths rounded to Ts).

        A segment starts at the sample where the previous one ended: a step takes its new
        value at that very sample, a ramp starts from the previous value there and reaches
        its target ``duration`` later.
        """
        ts = self.sample_time
        lengths = [(round(s.duration / ts), round(s.hold / ts)) for s in self.segments]
        values = np.full(sum(a + b for a, b in lengths) + 1, self.initial_speed)
        k0, current = 0, self.initial_speed
        for seg, (kd, kh) in zip(self.segments, lengths, strict=True):
            if seg.kind == "ramp" and kd > 0:
                target = float(seg.target)  # type: ignore[arg-type]
                values[k0 : k0 + kd + 1] = current + (target - current) * np.arange(kd + 1) / kd
            if seg.kind != "hold":
                current = float(seg.target)  # type: ignore[arg-type]
            values[k0 + kd :] = current
            k0 += kd + kh
        return values

    # -- construction from plain data ------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ReferenceProfile:
        """Validate and build from the plain-data form of the module docstring."""
        if not isinstance(data, Mapping):
            raise ProfileError(f"a profile is a mapping, got {type(data).__name__}")
        unknown = set(data) - _TOP_KEYS
        if unknown:
            raise ProfileError(f"unknown keys {sorted(unknown)}; allowed {sorted(_TOP_KEYS)}")
        for key in ("initial_speed", "segments"):
            if key not in data:
                raise ProfileError(f"missing {key!r}")
        raw_segments = data["segments"]
        if not isinstance(raw_segments, list):
            raise ProfileError("segments: expected a list of segments")
        opacity = data.get("opacity", {}) or {}
        if not isinstance(opacity, Mapping):
            raise ProfileError("opacity: expected a mapping with limit, transient_limit, ...")
        unknown = set(opacity) - _OPACITY_KEYS
        if unknown:
            raise ProfileError(
                f"opacity: unknown keys {sorted(unknown)}; allowed {sorted(_OPACITY_KEYS)}"
            )
        return cls(
            [_segment(i, s) for i, s in enumerate(raw_segments)],
            initial_speed=data["initial_speed"],
            sample_time=data.get("sample_time", 0.1),
            opacity_limit=opacity.get("limit", 1.0),
            transient_opacity_limit=opacity.get("transient_limit"),
            transient_window=opacity.get("transient_window", 2.0),
        )

    @classmethod
    def from_yaml(cls, source: str | Path) -> ReferenceProfile:
        """Build from a YAML file path or YAML text (safe_load: no code is executed)."""
        import yaml

        if isinstance(source, Path) or ("\n" not in source and (
                source.endswith((".yaml", ".yml")) or Path(source).is_file())):
            try:
                text = Path(source).read_text(encoding="utf-8")
            except OSError as exc:
                raise ProfileError(f"cannot read profile {source}: {exc.strerror}") from None
            except UnicodeDecodeError as exc:  # a binary file given as --profile
                raise ProfileError(
                    f"profile {source} is not a text (UTF-8) YAML file ({exc.reason})") from None
        else:
            text = source
        # libyaml's safe loader where PyYAML has it: the pure-Python scanner takes time
        # quadratic in the nesting ("[" * 5000: seconds), libyaml refuses past 1000 levels
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        try:
            data = yaml.load(text, Loader=loader)  # a safe loader: no object tags
        except yaml.YAMLError as exc:
            raise ProfileError(f"profile is not valid YAML: {exc}") from None
        except RecursionError:  # PyYAML recurses once per level: "[[[[..." of a few hundred
            raise ProfileError("profile is not valid YAML: nested too deeply") from None
        return cls.from_dict(data)

    def as_dict(self) -> dict[str, Any]:
        """The plain-data form (round-trips through :meth:`from_dict`)."""
        return {
            "sample_time": self.sample_time,
            "initial_speed": self.initial_speed,
            "segments": [s.as_dict() for s in self.segments],
            "opacity": {
                "limit": self.opacity_limit,
                "transient_limit": self.transient_opacity_limit,
                "transient_window": self.transient_window,
            },
        }

    # -- sampling ----------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Samples in the profile (sample 0 .. n_samples-1)."""
        return len(self._speed)

    @property
    def duration(self) -> float:
        """Seconds covered, (n_samples - 1) * Ts."""
        return (self.n_samples - 1) * self.sample_time

    def _at(self, array: np.ndarray, k: int) -> float:
        return float(array[min(max(int(k), 0), len(array) - 1)])

    def speed(self, k: int) -> float:
        """R_ref(k), rpm, for any integer k (held before the start and after the end)."""
        return self._at(self._speed, k)

    def opacity(self, k: int) -> float:
        """Op_ref(k), %, for any integer k (so Op_ref(k+d) is always available)."""
        return self._at(self._opacity, k)

    def is_transient(self, k: int) -> bool:
        """Whether sample k lies in a transient window (module docstring)."""
        return bool(self._at(self._transient, k))

    def speed_array(self, n: int | None = None) -> np.ndarray:
        """R_ref(0..n-1) (default: the whole profile)."""
        return np.array([self.speed(k) for k in range(n or self.n_samples)])

    def opacity_array(self, n: int | None = None) -> np.ndarray:
        """Op_ref(0..n-1) (default: the whole profile)."""
        return np.array([self.opacity(k) for k in range(n or self.n_samples)])


def acceleration_profile(sample_time: float = 0.1, opacity_limit: float = 1.0
                         ) -> ReferenceProfile:
    """The accelerations of Figure 11: 1000 -> 1600 -> 2000 rpm, steps with holds.

    Read from ``config/profiles/fig11.yaml`` of the installed package (the file the
    launch files and ``diesel-ros compare`` use too), sampled at ``sample_time`` and
    with ``opacity_limit`` as Op_ref.
    """
    data = _fig11()
    opacity = {**(data.get("opacity") or {}), "limit": opacity_limit}
    return ReferenceProfile.from_dict({**data, "sample_time": sample_time, "opacity": opacity})


@functools.lru_cache(maxsize=1)
def _fig11() -> dict[str, Any]:
    """The plain data of fig11.yaml, read once per process."""
    import yaml

    from diesel_ros.share import default_profile

    try:
        path = default_profile()
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ProfileError(f"cannot read the default profile (fig11.yaml): {exc}") from None
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: a profile is a mapping, got {type(data).__name__}")
    return data
