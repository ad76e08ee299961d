"""Environment construction: the paper's three tasks and any continuous-action gymnasium id."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np

#: The paper's tasks under their current gymnasium ids (Pendulum-v0, LunarLanderContinuous-v2 are gone).
PAPER_ENVS: tuple[str, ...] = ("Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3")


class EnvError(ValueError):
    pass


_SUPPORTED = f"supported: {', '.join(PAPER_ENVS)} (or any gymnasium id with a continuous Box action space)"


@functools.lru_cache(maxsize=None)
def _action_space_problem(env_id: str) -> str | None:
    """None if ``env_id`` makes an env with a continuous Box action space, else why not."""
    if env_id not in gym.registry:
        return f"unknown env {env_id!r}; {_SUPPORTED}"
    try:
        env = gym.make(env_id)
    except Exception as exc:  # a registered id whose dependencies are missing, say
        return f"cannot make env {env_id!r}: {str(exc).splitlines()[0]}"
    space = env.action_space
    env.close()
    if not isinstance(space, gym.spaces.Box) or not np.issubdtype(space.dtype, np.floating):
        return f"env {env_id!r} has a {type(space).__name__} action space, expected a continuous Box; {_SUPPORTED}"
    return None


def check_env_id(env_id: str) -> None:
    """Raise EnvError unless ``env_id`` is registered and has a continuous Box action space."""
    problem = _action_space_problem(env_id)
    if problem:
        raise EnvError(problem)


def make_env(env_id: str, render_mode: str | None = None) -> gym.Env:
    """Make ``env_id``; a discrete or unknown one is an EnvError naming the supported ids."""
    check_env_id(env_id)
    env = gym.make(env_id, render_mode=render_mode)
    return KeepDisplayOnClose(env) if render_mode == "rgb_array" else env


class KeepDisplayOnClose(gym.Wrapper):
    """Closing an rgb_array env must not close a pygame window that someone else owns.

    gymnasium's classic-control envs (Pendulum, MountainCar) call
    ``pygame.quit()`` in ``close()`` once they have rendered, even in
    rgb_array mode, where they only drew on an offscreen Surface; that would
    destroy the teaching window of ``ppmp teach``. In rgb_array mode the env
    owns no display, so its Surface is dropped before the env closes.
    """

    def close(self) -> None:
        inner = self.env.unwrapped
        if getattr(inner, "screen", None) is not None:
            inner.screen = None
        super().close()
