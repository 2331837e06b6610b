"""RoverConfig: every parameter of the multi-rover domain, validated, with a yaml round trip."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

SENSOR_MODELS = ("closest", "density")

DEFAULT_POI_POSITIONS: tuple[tuple[float, float], ...] = (
    (-8.0, 4.0),
    (-20.0, -4.0),  # type 0
    (8.0, 4.0),
    (20.0, -4.0),  # type 1
    (-8.0, -4.0),
    (-20.0, 4.0),  # type 2
    (8.0, -4.0),
    (20.0, 4.0),  # type 3
)
DEFAULT_POI_TYPES: tuple[int, ...] = (0, 0, 1, 1, 2, 2, 3, 3)

N_QUADRANTS = 4
# Upper bounds that catch typos (1e9 rovers) before they become allocations.
MAX_ROVERS = 4096
MAX_POIS = 4096
MAX_CYCLES = 1_000_000


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _int_tuple(name: str, value: Any) -> tuple[int, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ValueError(f"RoverConfig.{name}={value!r}: must be a list of integers")
    for i, v in enumerate(value):
        if not _is_int(v):
            raise ValueError(f"RoverConfig.{name}[{i}]={v!r}: must be an integer")
    return tuple(int(v) for v in value)


def _positions(value: Any) -> tuple[tuple[float, float], ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ValueError(f"RoverConfig.poi_positions={value!r}: must be a list of [x, y] pairs")
    out = []
    for i, pos in enumerate(value):
        if (
            isinstance(pos, (str, bytes))
            or not isinstance(pos, Sequence)
            or len(pos) != 2
            or not all(_is_real(c) and math.isfinite(c) for c in pos)
        ):
            raise ValueError(f"RoverConfig.poi_positions[{i}]={pos!r}: must be two finite numbers [x, y]")
        out.append((float(pos[0]), float(pos[1])))
    return tuple(out)


@dataclass(frozen=True)
class RoverConfig:
    """The multi-rover domain's parameters (defaults: the thesis' set-up, see README).

    The world is centred on the origin: x in [-world_width/2, world_width/2],
    y in [-world_height/2, world_height/2]. Rovers start uniformly in
    [-start_half_extent, start_half_extent]^2 with uniform random headings.
    """

    n_rovers: int = 8
    world_width: float = 48.0
    world_height: float = 20.0
    start_half_extent: float = 1.0
    poi_positions: tuple[tuple[float, float], ...] = DEFAULT_POI_POSITIONS
    poi_types: tuple[int, ...] = DEFAULT_POI_TYPES
    n_poi_types: int = 4
    sequence: tuple[int, ...] = (0, 1, 2, 3)
    coupling: int = 3
    obs_radius: float = 2.0
    max_speed: float = 0.5
    max_turn: float = 0.5
    max_cycles: int = 60
    sensor_model: str = "closest"
    time_feature: bool = False

    def __post_init__(self) -> None:
        # Normalise list inputs (from yaml or kwargs) to tuples, numpy scalars to Python numbers.
        object.__setattr__(self, "poi_positions", _positions(self.poi_positions))
        object.__setattr__(self, "poi_types", _int_tuple("poi_types", self.poi_types))
        object.__setattr__(self, "sequence", _int_tuple("sequence", self.sequence))
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        def fail(name: str, value: Any, why: str) -> None:
            raise ValueError(f"RoverConfig.{name}={value!r}: {why}")

        def check_int(name: str, low: int, high: int) -> None:
            value = getattr(self, name)
            if not _is_int(value):
                fail(name, value, f"must be an integer, not {type(value).__name__}")
            if not low <= value <= high:
                fail(name, value, f"must be in [{low}, {high}]")
            object.__setattr__(self, name, int(value))

        def check_positive(name: str) -> None:
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(value) or value <= 0:
                fail(name, value, "must be a finite number > 0")
            object.__setattr__(self, name, float(value))

        check_int("n_rovers", 1, MAX_ROVERS)
        check_int("n_poi_types", 1, MAX_POIS)
        check_int("max_cycles", 1, MAX_CYCLES)
        check_int("coupling", 1, MAX_ROVERS)
        if self.coupling > self.n_rovers:
            fail("coupling", self.coupling, f"exceeds n_rovers={self.n_rovers}")
        for name in ("world_width", "world_height", "obs_radius", "max_speed", "max_turn"):
            check_positive(name)
        half_w, half_h = self.world_width / 2, self.world_height / 2
        sh = self.start_half_extent
        if not _is_real(sh) or not math.isfinite(sh) or sh < 0 or sh > min(half_w, half_h):
            fail("start_half_extent", sh, f"must be a number in [0, {min(half_w, half_h)}]")
        object.__setattr__(self, "start_half_extent", float(sh))
        if self.sensor_model not in SENSOR_MODELS:
            fail("sensor_model", self.sensor_model, f"must be one of {SENSOR_MODELS}")
        if not isinstance(self.time_feature, (bool, np.bool_)):
            fail("time_feature", self.time_feature, "must be true or false")
        object.__setattr__(self, "time_feature", bool(self.time_feature))
        if len(self.poi_positions) == 0:
            fail("poi_positions", self.poi_positions, "needs at least one POI")
        if len(self.poi_positions) > MAX_POIS:
            fail("poi_positions", f"<{len(self.poi_positions)} POIs>", f"holds more than {MAX_POIS} POIs")
        if len(self.poi_types) != len(self.poi_positions):
            fail("poi_types", self.poi_types, f"has {len(self.poi_types)} entries for {len(self.poi_positions)} POIs")
        for i, pos in enumerate(self.poi_positions):
            if abs(pos[0]) > half_w or abs(pos[1]) > half_h:
                fail(
                    f"poi_positions[{i}]", pos, f"lies outside the world [-{half_w}, {half_w}] x [-{half_h}, {half_h}]"
                )
        for i, kind in enumerate(self.poi_types):
            if not 0 <= kind < self.n_poi_types:
                fail(f"poi_types[{i}]", kind, f"must be an integer in [0, {self.n_poi_types})")
        if len(self.sequence) == 0:
            fail("sequence", self.sequence, "must name at least one POI type")
        for i, kind in enumerate(self.sequence):
            if kind not in self.poi_types:
                fail(f"sequence[{i}]", kind, f"names a POI type that no POI has (types: {sorted(set(self.poi_types))})")

    # ------------------------------------------------------------------ derived sizes
    @property
    def n_pois(self) -> int:
        return len(self.poi_positions)

    @property
    def n_sensors(self) -> int:
        """Quadrant sensor values: 4 per POI type, then 4 for the other rovers."""
        return N_QUADRANTS * (self.n_poi_types + 1)

    @property
    def next_type_indices(self) -> range:
        """Where the one-hot of the next POI type needed sits in an observation."""
        return range(self.n_sensors, self.n_sensors + self.n_poi_types)

    @property
    def obs_dim(self) -> int:
        """Sensors, then the one-hot of the next type needed, then (optionally) time remaining."""
        return self.n_sensors + self.n_poi_types + int(self.time_feature)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "poi_positions":
                value = [list(p) for p in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RoverConfig:
        if not isinstance(data, dict):
            raise ValueError(f"RoverConfig: expected a mapping, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"RoverConfig: unknown fields {unknown} (known: {sorted(known)})")
        return cls(**data)

    def to_yaml(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    @classmethod
    def from_yaml(cls, path: str | Path) -> RoverConfig:
        return cls.from_dict(yaml.safe_load(Path(path).read_text()))
