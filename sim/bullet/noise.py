"""The sensing and traction noise of the bullet world (docs/bullet.md): presets and parameters."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from sim.bullet.chair import NOMINAL_WHEEL_FRICTION


@dataclass(frozen=True)
class NoiseModel:
    """Every parameter at its ideal value means the sensing equals the grid's tables."""

    range_sigma: float = 0.0  # m, Gaussian error of each range reading
    dropout: float = 0.0  # probability that a ray returns nothing (the reading is discarded)
    pass_through: float = 0.0  # probability that a ray misses a wall (glass, mirror): max range
    heading_sigma: float = 0.0  # rad, error of the heading the chair reads its scan with
    wheel_friction_min: float = NOMINAL_WHEEL_FRICTION  # tyre friction, drawn per primitive
    wheel_friction_max: float = NOMINAL_WHEEL_FRICTION  # uniformly in [min, max] (wheel slip)

    def __post_init__(self):
        for f in fields(self):  # an infinite error or friction is no model (and no JSON number)
            if not math.isfinite(getattr(self, f.name)):
                raise ValueError(f"noise {f.name} must be a finite number, got {getattr(self, f.name)}")
        for name in ("range_sigma", "heading_sigma"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"noise {name} must be >= 0, got {getattr(self, name)}")
        for name in ("dropout", "pass_through"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"noise {name} must be a probability in [0, 1], got {getattr(self, name)}")
        if not 0.0 < self.wheel_friction_min <= self.wheel_friction_max:
            raise ValueError("noise wheel_friction_min must be > 0 and <= wheel_friction_max")

    @property
    def is_ideal(self) -> bool:
        return self == PRESETS["ideal"]  # one model built once: every scan asks

    @property
    def varies_friction(self) -> bool:
        return self.wheel_friction_min != self.wheel_friction_max

    def as_dict(self) -> dict:
        return asdict(self)


PRESETS = {
    "ideal": NoiseModel(),
    # a 2D lidar indoors (2 cm range error, 5% missing returns, 1 in 500 through glass), an IMU
    # heading good to 2 degrees, tyres on floors from dusty tiles to carpet
    "realistic": NoiseModel(
        range_sigma=0.02, dropout=0.05, pass_through=0.002, heading_sigma=0.035,
        wheel_friction_min=0.4, wheel_friction_max=0.9,
    ),
}


def noise_model(spec: str | dict | NoiseModel | None = "ideal") -> NoiseModel:
    """A preset name, a :class:`NoiseModel`, or a dict of parameters (starting from the preset
    named by its optional ``"preset"`` key, else from ``ideal``)."""
    if spec is None:
        return PRESETS["ideal"]
    if isinstance(spec, NoiseModel):
        return spec
    if isinstance(spec, str):
        if spec not in PRESETS:
            raise ValueError(f"unknown noise preset {spec!r}; choose from {', '.join(PRESETS)} or pass a dict")
        return PRESETS[spec]
    if isinstance(spec, dict):
        params = dict(spec)
        base = params.pop("preset", "ideal")
        if base not in PRESETS:
            raise ValueError(f"unknown noise preset {base!r}; choose from {', '.join(PRESETS)}")
        known = {f.name for f in fields(NoiseModel)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown noise parameter {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return replace(PRESETS[base], **{k: float(v) for k, v in params.items()})
    raise ValueError(f"noise must be a preset name or a dict of parameters, got {type(spec).__name__}")


def noise_name(spec: str | dict | NoiseModel | None) -> str:
    """A short label for reports: the preset's name, or ``custom``."""
    model = noise_model(spec)
    for name, preset in PRESETS.items():
        if model == preset:
            return name
    return "custom"
