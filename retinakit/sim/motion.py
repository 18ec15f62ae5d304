"""Moving targets: the path the target object follows on the table between control steps.

``HandEyeConfig.object_motion`` picks the path; between two control steps the object moves by
``object_speed`` x ``dt`` along it (then the arm moves: the clamp and the reward follow the
object's current position). Every path is drawn at the episode's reset from a child of the
episode's generator (``rng.spawn``), so the same seed gives the same path, and a static object
draws nothing (its episodes stay exactly as before).

- ``static``: the object does not move (the paper's scene; the default).
- ``linear``: a straight line in a random direction at constant speed, bouncing (mirror
  reflection) off the edges of the spawn region: ``fold(start + velocity * t)`` per axis.
- ``circle``: a circle of radius ``motion_radius`` at constant speed, in a random sense of
  rotation; its centre is the spawn point moved inside the spawn region shrunk by the radius,
  and the object starts on it at a random angle:
  ``centre + radius * (cos(phase + omega * t), sin(phase + omega * t))``, omega = +-speed/radius.
- ``random-walk``: constant speed, the heading diffusing by ``walk_turn`` rad per sqrt(s)
  (a Gaussian turn of ``walk_turn * sqrt(dt)`` each step), bouncing off the spawn region's edges.

Positions are world (x, y) in metres at the table top; the object keeps its spawn orientation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MOTIONS = ("static", "linear", "circle", "random-walk")


def fold(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Reflect positions into ``[lo, hi]`` per axis (a ball bouncing between two walls)."""
    x, lo, hi = (np.asarray(a, dtype=np.float64) for a in (x, lo, hi))
    span = hi - lo
    safe = np.where(span > 0, span, 1.0)
    y = np.mod(x - lo, 2 * safe)
    y = np.where(y > safe, 2 * safe - y, y)
    return np.where(span > 0, lo + y, lo)


@dataclass
class ObjectPath:
    """One episode's path: ``position(t)`` for linear and circle (analytic), ``advance(dt)``
    for all (the next position after dt; random-walk is only stepped)."""

    kind: str
    start: np.ndarray
    speed: float
    lo: np.ndarray
    hi: np.ndarray
    #: linear: the velocity (m/s); random-walk: the current heading as a unit vector.
    direction: np.ndarray = field(default_factory=lambda: np.zeros(2))
    centre: np.ndarray = field(default_factory=lambda: np.zeros(2))
    radius: float = 0.0
    phase: float = 0.0
    #: circle: angular velocity (rad/s), its sign the sense of rotation.
    omega: float = 0.0
    walk_turn: float = 0.0
    rng: np.random.Generator | None = field(default=None, repr=False)
    time: float = 0.0
    current: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        self.current = np.asarray(self.start, dtype=np.float64).copy()

    def position(self, t: float) -> np.ndarray:
        """The analytic position at time t (s) since the reset (static, linear, circle)."""
        if self.kind == "static":
            return self.start.copy()
        if self.kind == "linear":
            return fold(self.start + self.direction * self.speed * t, self.lo, self.hi)
        if self.kind == "circle":
            angle = self.phase + self.omega * t
            return self.centre + self.radius * np.array([np.cos(angle), np.sin(angle)])
        raise ValueError(f"a {self.kind} path has no closed form: step it with advance(dt)")

    def advance(self, dt: float) -> np.ndarray:
        """Move on by dt seconds; returns the new (x, y)."""
        self.time += dt
        if self.kind != "random-walk":
            self.current = self.position(self.time)
            return self.current.copy()
        assert self.rng is not None
        turn = float(self.rng.normal(0.0, self.walk_turn * np.sqrt(dt)))
        c, s = np.cos(turn), np.sin(turn)
        d = self.direction
        self.direction = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
        raw = self.current + self.direction * self.speed * dt
        folded = fold(raw, self.lo, self.hi)
        # a bounce flips the heading's component across the wall it hit
        flipped = (raw < self.lo) | (raw > self.hi)
        self.direction = np.where(flipped, -self.direction, self.direction)
        self.current = folded
        return self.current.copy()


def draw_path(kind: str, start_xy: np.ndarray, speed: float,
              region: tuple[float, float, float, float], rng: np.random.Generator, *,
              radius: float = 0.05, walk_turn: float = 1.0) -> ObjectPath:
    """The episode's path from the spawn point (see the module docstring for each kind)."""
    x0, x1, y0, y1 = region
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    start = np.asarray(start_xy, dtype=np.float64)[:2].copy()
    if kind == "static":
        return ObjectPath(kind, start, 0.0, lo, hi)
    angle = float(rng.uniform(-np.pi, np.pi))
    heading = np.array([np.cos(angle), np.sin(angle)])
    if kind == "linear":
        return ObjectPath(kind, start, speed, lo, hi, direction=heading)
    if kind == "circle":
        inner_lo = np.minimum(lo + radius, (lo + hi) / 2)
        inner_hi = np.maximum(hi - radius, (lo + hi) / 2)
        centre = np.clip(start, inner_lo, inner_hi)
        sense = 1.0 if rng.uniform() < 0.5 else -1.0
        phase = float(rng.uniform(-np.pi, np.pi))
        path = ObjectPath(kind, centre + radius * np.array([np.cos(phase), np.sin(phase)]),
                          speed, lo, hi, centre=centre, radius=radius, phase=phase,
                          omega=sense * speed / radius)
        return path
    if kind == "random-walk":
        return ObjectPath(kind, start, speed, lo, hi, direction=heading, walk_turn=walk_turn,
                          rng=rng)
    raise ValueError(f"object_motion: expected one of {', '.join(MOTIONS)}, found {kind!r}")
