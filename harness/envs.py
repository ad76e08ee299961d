"""Environment construction: the paper's three tasks and any continuous-action gymnasium id.

An id may name the module that registers it, as gymnasium's ``module:id``
convention does (``my_package.envs:MyEnv-v0``): the module is imported first,
here and in every worker, because the id travels with the run's config.
"""

from __future__ import annotations

import functools
import importlib
import json
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from harness.fields import did_you_mean

#: The paper's tasks under their current gymnasium ids (Pendulum-v0, LunarLanderContinuous-v2 are gone).
PAPER_ENVS: tuple[str, ...] = ("Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3")
#: The authors' LunarLander (gym before 0.10.6: another height scaling; harness/authors_lander.py).
AUTHORS_LANDER = "LunarLanderContinuousAuthors-v2"

# Registered on import, so every process that makes envs (grid workers, Ray tasks) knows it; the entry point's
# module (Box2D) loads only when the env is made.
if AUTHORS_LANDER not in gym.registry:
    gym.register(id=AUTHORS_LANDER, entry_point="harness.authors_lander:AuthorsLunarLander", max_episode_steps=1000,
                 reward_threshold=200)


class EnvError(ValueError):
    pass


_SUPPORTED = f"supported: {', '.join(PAPER_ENVS)} (or any gymnasium id with a continuous Box action space)"


def split_env_id(env_id: str) -> tuple[str | None, str]:
    """``"pkg.mod:MyEnv-v0"`` -> ``("pkg.mod", "MyEnv-v0")``; a plain id has no module."""
    module, sep, name = env_id.rpartition(":")
    return (module, name) if sep else (None, env_id)


def _import_env_module(env_id: str) -> str:
    """Import the module of a ``module:id`` env id; return the id without it."""
    module, name = split_env_id(env_id)
    if module is not None:
        try:
            importlib.import_module(module)
        except Exception as exc:  # ImportError or whatever the module raises on import
            detail = str(exc).splitlines()[0] if str(exc) else ""
            raise EnvError(f"env {env_id!r}: cannot import module {module!r} ({type(exc).__name__}: {detail}); "
                           f"expected a module on the Python path (PYTHONPATH) that registers {name!r}") from None
    return name


def env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """``gym.spec`` that also understands ``module:id`` (gymnasium's own ``spec`` does not)."""
    return gym.spec(_import_env_module(env_id))


@functools.cache
def _action_space_problem(env_id: str, kwargs_json: str = "{}") -> str | None:
    """None if ``env_id`` makes an env with a continuous Box action space, else why not."""
    try:
        name = _import_env_module(env_id)
    except EnvError as exc:
        return str(exc)
    if name not in gym.registry:
        where = f" (module {split_env_id(env_id)[0]!r} did not register it)" if name != env_id else \
            did_you_mean(name, gym.registry, cutoff=0.75)  # gymnasium registers a hundred ids: close ones only
        return f"unknown env {name!r}{where}; {_SUPPORTED}"
    kwargs = json.loads(kwargs_json)
    try:
        env = gym.make(env_id, **kwargs)
    except Exception as exc:  # a registered id whose dependencies are missing, or a bad keyword
        with_kwargs = f" with env_kwargs {kwargs}" if kwargs else ""
        return f"cannot make env {env_id!r}{with_kwargs}: {str(exc).splitlines()[0]}"
    space = env.action_space
    env.close()
    if not isinstance(space, gym.spaces.Box) or not np.issubdtype(space.dtype, np.floating):
        return f"env {env_id!r} has a {type(space).__name__} action space, expected a continuous Box; {_SUPPORTED}"
    return None


def _kwargs_key(env_kwargs: Mapping[str, Any] | None) -> str:
    try:
        return json.dumps(dict(env_kwargs or {}), sort_keys=True)
    except TypeError:
        raise EnvError(f"env_kwargs must be plain data (numbers, strings, lists, mappings), got "
                       f"{dict(env_kwargs or {})!r}") from None


def check_env_id(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> None:
    """Raise EnvError unless ``env_id`` (with ``env_kwargs``) makes an env with a continuous Box action space."""
    problem = _action_space_problem(env_id, _kwargs_key(env_kwargs))
    if problem:
        raise EnvError(problem)


def make_env(env_id: str, render_mode: str | None = None, max_episode_steps: int | None = None,
             env_kwargs: Mapping[str, Any] | None = None) -> gym.Env:
    """Make ``env_id``; a discrete or unknown one is an EnvError naming the supported ids.

    ``max_episode_steps`` replaces the registered time limit (gymnasium's TimeLimit), so it
    lengthens episodes as well as shortening them; ``env_kwargs`` go to the env's constructor.
    """
    check_env_id(env_id, env_kwargs)
    env = gym.make(env_id, render_mode=render_mode, max_episode_steps=max_episode_steps, **dict(env_kwargs or {}))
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


@functools.cache
def action_dim(env_id: str) -> int:
    """The size of ``env_id``'s action vector (made once per id)."""
    env = gym.make(env_id)
    try:
        return int(np.prod(env.action_space.shape))
    finally:
        env.close()
