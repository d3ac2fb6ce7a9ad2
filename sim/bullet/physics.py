"""Physics profiles of the bullet world by name (docs/bullet.md, "Physics profiles").

A profile is every setting that trades simulation work for fidelity: the physics step (the
control period stays 1/60 s whatever the step), the constraint solver's iterations and friction
model, whether the chair's fixed links are merged into its base at load, which contacts the
solver sees, and where a primitive may stop (every profile keeps the documented guarantee of
3 cm and 2 degrees). Two presets: ``accurate`` (the reference: the settings the world was built
and validated with) and ``fast`` (the default: 4.7 times the primitives per core in the
measurement of docs/bullet.md, with the grid abstraction still exact;
``scripts/bench_bullet.py`` measures both in one run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

#: The controllers run at about 60 Hz whatever the physics step (4 x 1/240 s, or 1 x 1/60 s).
CONTROL_PERIOD = 1.0 / 60.0


@dataclass(frozen=True)
class PhysicsProfile:
    """The settings of one profile; the defaults are the ``accurate`` reference."""

    #: physics step (s); ``round(1/60 / time_step)`` of them make one control period
    time_step: float = 1.0 / 240.0
    #: the constraint solver's iterations per physics step (PyBullet's default is 50)
    solver_iterations: int = 10
    #: Coulomb friction as a cone (PyBullet's default) or as its pyramid approximation
    cone_friction: bool = True
    #: load the chair with its fixed links (seat, back, casters, sensor mount) merged into the
    #: chassis: 3 links instead of 10 for the engine to integrate
    merge_fixed_links: bool = False
    #: contacts of the chair farther apart than this (m) are left out of the solver (None:
    #: PyBullet's default, every contact the collision detection keeps, which holds the
    #: speculative contacts of the casters hovering 2-4 mm over the floor); 0 solves only
    #: touching or penetrating contacts
    contact_processing_threshold: float | None = None
    #: a primitive stops once within this distance (m) of its target along its line ...
    stop_distance: float = 0.01
    #: ... and this heading error (rad) ...
    stop_heading: float = math.radians(0.5)
    #: ... at less than this speed (m/s) and yaw rate (rad/s)
    stop_speed: float = 0.03
    #: control periods of zero wheel command that end every primitive
    settle_periods: int = 2

    def __post_init__(self):
        if not 0.0 < self.time_step <= CONTROL_PERIOD * (1 + 1e-9):
            raise ValueError(f"physics time_step must be in (0, 1/60] s (at most the control period), "
                             f"got {self.time_step}")
        if int(self.solver_iterations) != self.solver_iterations or self.solver_iterations < 1:
            raise ValueError(f"physics solver_iterations must be a positive whole number, got {self.solver_iterations}")
        if int(self.settle_periods) != self.settle_periods or self.settle_periods < 0:
            raise ValueError(f"physics settle_periods must be a whole number >= 0, got {self.settle_periods}")
        if self.contact_processing_threshold is not None and not self.contact_processing_threshold >= 0.0:
            raise ValueError(f"physics contact_processing_threshold must be >= 0 or None, "
                             f"got {self.contact_processing_threshold}")
        for name in ("stop_distance", "stop_heading", "stop_speed"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"physics {name} must be > 0, got {getattr(self, name)}")


PROFILES = {
    "accurate": PhysicsProfile(),
    # each setting measured alone and together by scripts/bench_bullet.py (docs/bullet.md)
    "fast": PhysicsProfile(
        time_step=1.0 / 60.0, merge_fixed_links=True, contact_processing_threshold=0.0,
        stop_distance=0.02, stop_heading=math.radians(1.5), stop_speed=0.1, settle_periods=0,
    ),
}
DEFAULT_PHYSICS = "fast"


def physics_profile(spec: str | PhysicsProfile | None = None) -> PhysicsProfile:
    """A profile by name (None: :data:`DEFAULT_PHYSICS`), or a :class:`PhysicsProfile` as is."""
    if spec is None:
        return PROFILES[DEFAULT_PHYSICS]
    if isinstance(spec, PhysicsProfile):
        return spec
    if isinstance(spec, str):
        if spec not in PROFILES:
            raise ValueError(f"unknown physics profile {spec!r}; choose from {', '.join(PROFILES)}")
        return PROFILES[spec]
    raise ValueError(f"physics must be a profile name or a PhysicsProfile, got {type(spec).__name__}")


def with_time_step(spec: str | PhysicsProfile | None, time_step: float | None) -> PhysicsProfile:
    """The profile ``spec`` with its physics step replaced by ``time_step`` (None: kept)."""
    profile = physics_profile(spec)
    return profile if time_step is None else replace(profile, time_step=float(time_step))


def physics_name(spec: str | PhysicsProfile | None) -> str:
    """A short label for reports: the preset's name, or ``custom``."""
    profile = physics_profile(spec)
    for name, preset in PROFILES.items():
        if profile == preset:
            return name
    return "custom"


def describe(profile: PhysicsProfile) -> dict:
    """The profile as plain numbers (episode metadata, reports)."""
    return {f.name: getattr(profile, f.name) for f in fields(profile)}
