"""Log option-driven multi-agent rollouts to rerun (rerun-sdk 0.41).

Entities (timeline `step`, plus `episode`):
  world/bounds, world/landmarks, world/landmark_radii   static scene (from a Scene2D)
  world/agents              each agent as a point labelled with the option it runs
  world/trails              each agent's path so far (a line strip per agent)
  options/log               a text line whenever an agent's option changes
  q_values/<agent>/<option> each agent's Q-values at its decisions
  progress, reward          scalar series given by the caller
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb


@dataclass(frozen=True)
class Scene2D:
    """Static 2-D scene: bounds (xmin, xmax, ymin, ymax) and landmarks with colours, radii, labels."""

    bounds: tuple[float, float, float, float]
    landmarks: np.ndarray  # [P, 2]
    colors: np.ndarray  # [P, 3] uint8
    radii: np.ndarray  # [P]
    labels: Sequence[str]


def default_blueprint() -> rrb.Blueprint:
    """The 2-D world beside the Q-value time series and the option log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/world", name="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/q_values", name="Q-values"),
                rrb.TimeSeriesView(origin="/", contents=["/progress", "/reward"], name="progress"),
                rrb.TextLogView(origin="/options", name="option log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _circle(centre: np.ndarray, radius: float, n: int = 48) -> np.ndarray:
    angle = np.linspace(0, 2 * np.pi, n)
    return centre + radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


class RerunRolloutLogger:
    """One recording, streamed to an .rrd file (`rrd_path`) or to a spawned viewer (`spawn=True`).

    Call `log_scene` once, `start_episode` and `log_step` per primitive step, then `close`.
    """

    def __init__(
        self,
        application_id: str,
        agent_names: Sequence[str],
        option_names: Sequence[str],
        *,
        rrd_path: str | Path | None = None,
        spawn: bool = False,
    ) -> None:
        if (rrd_path is None) == (not spawn):
            raise ValueError("give exactly one of rrd_path or spawn=True")
        self.rec = rr.RecordingStream(application_id)
        self.rrd_path = None if rrd_path is None else Path(rrd_path)
        if self.rrd_path is not None:
            self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(str(self.rrd_path), default_blueprint=default_blueprint())
        else:
            self.rec.spawn(default_blueprint=default_blueprint())
        self.agent_names = list(agent_names)
        self.option_names = list(option_names)
        self.colors = (np.array(_palette(len(agent_names))) * 255).astype(np.uint8)
        self._trails: list[list[np.ndarray]] = []
        self._last_option: list[int | None] = []
        self.step = 0

    def log_scene(self, scene: Scene2D) -> None:
        """Log the static scene: the world's bounds, the landmarks and their radii."""
        xmin, xmax, ymin, ymax = scene.bounds
        self.rec.log(
            "world/bounds",
            rr.LineStrips2D(
                [[[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]]], colors=[[128, 128, 128]]
            ),
            static=True,
        )
        self.rec.log(
            "world/landmarks",
            rr.Points2D(scene.landmarks, colors=scene.colors, radii=0.4, labels=list(scene.labels)),
            static=True,
        )
        self.rec.log(
            "world/landmark_radii",
            rr.LineStrips2D([_circle(c, r) for c, r in zip(scene.landmarks, scene.radii)], colors=scene.colors),
            static=True,
        )

    def start_episode(self, episode: int) -> None:
        """Start episode `episode` on rerun's episode timeline (trails restart)."""
        self._trails = [[] for _ in self.agent_names]
        self._last_option = [None] * len(self.agent_names)
        self.rec.set_time("episode", sequence=episode)

    def log_step(
        self,
        positions: np.ndarray | None,
        options: Sequence[int],
        q_values: np.ndarray | None = None,
        scalars: dict[str, float] | None = None,
    ) -> None:
        """Log one step.

        Args:
            positions: [N, 2] agents' positions, or None for an env without positions (then each
                agent's option is a time series `options/<agent>`).
            options: [N] the options running now.
            q_values: [N, K] where agents just decided (NaN rows for the others), or None.
            scalars: other time series by name (a team reward, for instance).
        """
        rec = self.rec
        rec.set_time("step", sequence=self.step)
        if positions is not None:
            for trail, p in zip(self._trails, positions):
                trail.append(np.asarray(p, dtype=np.float64))
            labels = [f"{a}: {self.option_names[o]}" for a, o in zip(self.agent_names, options)]
            rec.log("world/agents", rr.Points2D(positions, colors=self.colors, radii=0.35, labels=labels))
            rec.log("world/trails", rr.LineStrips2D([np.stack(t) for t in self._trails], colors=self.colors))
        else:
            for agent, option in zip(self.agent_names, options):
                rec.log(f"options/{agent}", rr.Scalars(float(option)))
        for i, option in enumerate(options):
            if option != self._last_option[i]:
                rec.log("options/log", rr.TextLog(f"{self.agent_names[i]} -> {self.option_names[option]}"))
                self._last_option[i] = int(option)
        if q_values is not None:
            for i, agent in enumerate(self.agent_names):
                if np.isfinite(q_values[i]).all():
                    for k, name in enumerate(self.option_names):
                        rec.log(f"q_values/{agent}/{name}", rr.Scalars(float(q_values[i, k])))
        for name, value in (scalars or {}).items():
            rec.log(name, rr.Scalars(float(value)))
        self.step += 1

    def close(self) -> Path | None:
        """Flush everything to the sink; returns the .rrd path when writing a file."""
        self.rec.flush()
        self.rec.disconnect()
        return self.rrd_path


def _palette(n: int) -> list[tuple[float, float, float]]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10)[:3] for i in range(n)]
