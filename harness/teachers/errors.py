"""Erroneous-feedback models. Each takes the uniform draws as input so the teacher
can draw them every step (common random numbers across agents)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

ErrorModel = Callable[[np.ndarray, float, np.ndarray], tuple[np.ndarray, bool]]


def vector_error(h: np.ndarray, eps: float, u: np.ndarray) -> tuple[np.ndarray, bool]:
    """With probability eps negate the whole h (the reference code). ``u[0]`` decides."""
    if u[0] < eps:
        return -h, True
    return h, False


def per_dim_error(h: np.ndarray, eps: float, u: np.ndarray) -> tuple[np.ndarray, bool]:
    """Flip each nonzero component independently with probability eps (D-COACH's code)."""
    flip = (u[: h.shape[0]] < eps) & (h != 0)
    if not flip.any():
        return h, False
    return np.where(flip, -h, h), True


ERROR_MODELS: dict[str, ErrorModel] = {"vector": vector_error, "per_dim": per_dim_error}
