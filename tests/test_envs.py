from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from harness.envs import PAPER_ENVS, EnvError, check_env_id, make_env


@pytest.mark.parametrize("env_id", PAPER_ENVS)
def test_paper_envs_have_continuous_box_actions(env_id):
    env = make_env(env_id)
    assert np.issubdtype(env.action_space.dtype, np.floating)
    env.close()


@pytest.mark.parametrize("env_id, act_dim", [("BipedalWalker-v3", 4), ("tests.custom_env:ShortPendulum-v0", 1)])
def test_any_continuous_gymnasium_id_is_accepted(env_id, act_dim):
    """Not only the paper's envs: a continuous Box id that gymnasium ships, or one a module registers."""
    assert env_id not in PAPER_ENVS
    assert check_env_id(env_id) is None  # no EnvError
    env = make_env(env_id)
    try:
        assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (act_dim,)
        assert np.issubdtype(env.action_space.dtype, np.floating)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.parametrize("env_id, message", [("NoSuchEnv-v9", "unknown env 'NoSuchEnv-v9'"),
                                             ("CartPole-v1", "Discrete action space"),
                                             ("LunarLander-v3", "Discrete action space")])
def test_unknown_or_discrete_env_names_it_and_lists_supported(env_id, message):
    with pytest.raises(EnvError) as info:
        make_env(env_id)
    text = str(info.value)
    assert message in text and "Pendulum-v1" in text and "\n" not in text
