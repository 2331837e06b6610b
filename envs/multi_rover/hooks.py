"""The multi-rover domain's hooks for the zoo: its native batched core, the next-type sync
indices, its rerun scene, the library check against the rover config, agent names."""

from __future__ import annotations

from typing import Any

import numpy as np

from options_rl.envs.multi_rover.config import RoverConfig
from options_rl.envs.multi_rover.core import BatchedRoverCore

# Env settings the skills never see (they read the quadrant sensors only, not the time): a library trained
# without them still fits an env that has them.
SKILL_BLIND_FIELDS = ("time_feature", "sequence", "max_cycles")


class RoverHooks:
    def config(self, spec: Any) -> RoverConfig:
        return RoverConfig.from_dict(spec.env_kwargs)

    def make_batched(self, spec: Any, n_envs: int) -> BatchedRoverCore:
        return BatchedRoverCore(self.config(spec), n_envs=n_envs)

    def sync_indices(self, spec: Any) -> range:
        """All rovers choose again when these observation entries change: the one-hot of the
        next type needed (the sequence advanced)."""
        return self.config(spec).next_type_indices

    def check_library(self, spec: Any, library: Any, source: str) -> None:
        wanted = {k: v for k, v in self.config(spec).to_dict().items() if k not in SKILL_BLIND_FIELDS}
        blind = {k: library.env_config.get(k) for k in SKILL_BLIND_FIELDS}
        library.check_compatible(env_config={**blind, **wanted}, source=source)

    def scene(self, spec: Any) -> dict[str, Any]:
        """The static 2-D scene for rerun: bounds, the POIs with their type colours, radii, labels."""
        from matplotlib.colors import to_rgb

        from options_rl.envs.multi_rover.rendering import type_colour

        cfg = self.config(spec)
        colours = (np.array([to_rgb(type_colour(k)) for k in cfg.poi_types]) * 255).astype(np.uint8)
        return {
            "bounds": (-cfg.world_width / 2, cfg.world_width / 2, -cfg.world_height / 2, cfg.world_height / 2),
            "landmarks": np.asarray(cfg.poi_positions),
            "colors": colours,
            "radii": np.full(cfg.n_pois, cfg.obs_radius),
            "labels": [f"type {k}" for k in cfg.poi_types],
        }

    def agent_names(self, spec: Any) -> list[str]:
        return [f"rover_{i}" for i in range(self.config(spec).n_rovers)]

    def scripted_teams(self, spec: Any, library: Any) -> dict[str, tuple[str, Any]]:
        """The scripted split team on the library's skills: at each decision, every rover takes
        the skill of its group's next type (scripted.split_schedule_types), where the library has
        one skill per type named to_type_<k>."""
        from options_rl.envs.multi_rover.scripted import split_schedule_types

        config = self.config(spec)
        names = list(library.names)
        wanted = [f"to_type_{k}" for k in range(config.n_poi_types)]
        if not set(wanted) <= set(names):
            return {}
        index_of_type = np.array([names.index(n) for n in wanted])

        def choose(point: Any, runner: Any) -> np.ndarray:
            return index_of_type[split_schedule_types(config, runner.env.progress)]

        return {"scripted_split": ("scripted split team (each group heads for its next type)", choose)}


HOOKS = RoverHooks()
