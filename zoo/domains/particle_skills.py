"""The skill library of the particle-spread domain (mpe2 simple_spread_v3): one scripted
"go to landmark k" option per landmark and one option trained with Stable-Baselines3 PPO
(go to landmark 0, on the single-agent view of options_rl.envs.particle_spread.single_agent).

    options-rl train skills --env mpe2.simple_spread_v3:parallel_env --env-kwargs N:3 max_cycles:25 continuous_actions:false
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from options_rl.envs.particle_spread.controllers import AtLandmark, ToLandmark
from options_rl.envs.particle_spread.single_agent import GoToLandmarkEnv
from options_rl.options import Option, OptionLibrary

OPTION_STEPS = 5  # primitive steps per option: 5 decisions in a 25-step episode
PPO_TIMESTEPS = 30_000


def train_ppo_skill(env_kwargs: dict[str, Any], seed: int, timesteps: int = PPO_TIMESTEPS) -> Any:
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    env = GoToLandmarkEnv(k=0, **env_kwargs)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=500,
        batch_size=100,
        learning_rate=1e-3,
        gamma=0.95,
        seed=seed,
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes an empty tempdir/SB3-<date> folder
    return model.learn(timesteps)


def build_skills(
    spec: Any, seed: int = 0, progress: bool = True, timesteps: int = PPO_TIMESTEPS
) -> tuple[OptionLibrary, str]:
    """(library, summary line): scripted to_landmark_k for every landmark, and ppo_to_landmark_0."""
    env = spec.make_parallel()
    agent = env.possible_agents[0]
    if env.action_space(agent).__class__.__name__ != "Discrete":
        raise ValueError("the particle-spread skills act in Discrete(5): give --env-kwargs continuous_actions:false")
    n_landmarks = len(env.possible_agents)
    start = time.perf_counter()
    ppo = train_ppo_skill(dict(spec.env_kwargs), seed, timesteps)
    seconds = time.perf_counter() - start
    # The terminations (arrival at the landmark) matter in decision_mode: termination only.
    options = [
        Option(ToLandmark(k), name=f"to_landmark_{k}", max_steps=OPTION_STEPS, termination=AtLandmark(k))
        for k in range(n_landmarks)
    ]
    options.append(Option.from_sb3(ppo, name="ppo_to_landmark_0", max_steps=OPTION_STEPS, termination=AtLandmark(0)))
    training = {"seed": seed, "ppo_timesteps": timesteps, "ppo_seconds": seconds}
    library = OptionLibrary(
        options,
        observation_space=env.observation_space(agent),
        action_space=env.action_space(agent),
        env_config=dict(spec.env_kwargs),
        training=training,
    )
    obs, _ = GoToLandmarkEnv(k=0, **spec.env_kwargs).reset(seed=seed + 1)
    agree = np.mean([int(options[-1].act(obs)) == int(options[0].act(obs))])
    return library, (
        f"{n_landmarks} scripted options and 1 PPO option ({timesteps} env steps, {seconds:.0f} s; "
        f"agrees with the scripted to_landmark_0 at a start: {bool(agree)})"
    )
