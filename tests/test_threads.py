"""learn() trains with one torch thread unless the user chose a count (options_rl.learners.threads)."""

from __future__ import annotations

import pytest
import torch

from options_rl.learners import OptionSelectors, SelectorConfig, threads
from tests.tiny_parallel_envs import line_options, line_world


def threads_during_learn() -> int:
    seen = []
    model = OptionSelectors(line_world, line_options(), SelectorConfig(n_parallel_episodes=2, learning_starts=2))
    model.learn(4, callback=lambda m: seen.append(torch.get_num_threads()))
    return seen[0]


@pytest.fixture
def no_user_choice(monkeypatch):
    for name in (threads.VARIABLE, *threads.USER_VARIABLES):
        monkeypatch.delenv(name, raising=False)
    before = torch.get_num_threads()
    monkeypatch.setattr(threads, "_AT_IMPORT", 2)
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_one_thread_by_default_and_the_count_given_back(no_user_choice):
    assert threads_during_learn() == 1
    assert torch.get_num_threads() == 2


def test_the_users_choice_wins(no_user_choice, monkeypatch):
    monkeypatch.setenv(threads.VARIABLE, "2")
    torch.set_num_threads(1)
    monkeypatch.setattr(threads, "_AT_IMPORT", 1)
    assert threads_during_learn() == 2  # OPTIONS_RL_TORCH_THREADS asks for a count
    monkeypatch.delenv(threads.VARIABLE)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    torch.set_num_threads(2)
    assert threads_during_learn() == 2  # OMP_NUM_THREADS: left alone
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setattr(threads, "_AT_IMPORT", 3)  # torch.set_num_threads(2) after the import
    assert threads_during_learn() == 2
    monkeypatch.setenv(threads.VARIABLE, "zero")
    with pytest.raises(ValueError, match="OPTIONS_RL_TORCH_THREADS='zero'"):
        threads_during_learn()
