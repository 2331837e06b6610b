"""--device: the CPU path is the default's, bit for bit; on a CUDA machine a few updates there
match the CPU's within float tolerance (skipped where there is no CUDA device)."""

import numpy as np
import pytest
import torch

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.devices import resolve_device
from options_rl.wrappers import BatchedOptionRunner
from tests.test_learners import FAST
from tests.test_wrappers import rover_skills

VARIANTS = {
    "independent": {},
    "qmix": {"mixer": "qmix", "hysteretic_weight": 0.2},
    "shared": {"parameter_sharing": "full"},
}


def train(device: str, **overrides) -> OptionSelectors:
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    config = SelectorConfig(**{**FAST, "n_parallel_episodes": 8, "learning_starts": 8, **overrides})
    return OptionSelectors(runner, config=config, seed=4, device=device).learn(32)


@pytest.mark.parametrize(
    "variant", [pytest.param(v, marks=pytest.mark.slow) if v == "qmix" else v for v in sorted(VARIANTS)]
)
def test_device_cpu_and_auto_here_give_the_default_results(variant):
    reference = train("cpu", **VARIANTS[variant])
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    default = OptionSelectors(runner, config=reference.config, seed=4).learn(32)
    obs = BatchedRoverCore(RoverConfig(), n_envs=6).reset(seed=2)
    np.testing.assert_array_equal(default.q_values(obs), reference.q_values(obs))
    if not torch.cuda.is_available():
        np.testing.assert_array_equal(train("auto", **VARIANTS[variant]).q_values(obs), reference.q_values(obs))


def test_a_device_this_machine_lacks_is_refused_by_name():
    with pytest.raises(ValueError, match="tpu"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            resolve_device("cuda")


def sampled_batch(model: OptionSelectors) -> dict[str, torch.Tensor]:
    learner = model.learner
    if hasattr(learner, "joint_buffer"):
        inds = np.arange(model.config.batch_size)
        return {k: torch.as_tensor(v) for k, v in learner.joint_buffer.arrays(inds).items()}
    return learner.sample(1.0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_a_few_updates_on_cuda_match_the_cpu(variant, tmp_path):
    cpu = train("cpu", **VARIANTS[variant])
    path = cpu.save(tmp_path / "model.zip")
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    on_cpu, on_cuda = OptionSelectors.load(path, runner), OptionSelectors.load(path, runner, device="cuda")
    assert next(on_cuda.q_net.parameters()).is_cuda
    batch = sampled_batch(cpu)
    for _ in range(3):  # the same batch, three Adam steps on each device
        for model in (on_cpu, on_cuda):
            device_batch = {k: v.to(model.device) if k != "indices" else v for k, v in batch.items()}
            loss = model.loss(device_batch)
            model.learner.apply(loss[0] if isinstance(loss, tuple) else loss)
    obs = BatchedRoverCore(RoverConfig(), n_envs=6).reset(seed=2)
    # float reductions differ between the devices: equal within float32 tolerance
    np.testing.assert_allclose(on_cuda.q_values(obs), on_cpu.q_values(obs), rtol=1e-4, atol=1e-5)
