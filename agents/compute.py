"""Where an agent computes: the torch device and the precision of its matrix products.

Neither changes what an agent learns beyond float rounding (``device``) or bf16 rounding of the
matrix products (``precision``: master weights, gradients and Adam state stay fp32). The capability
check is this module's one function that asks the hardware, so the refusal path is visible even on
machines where it cannot be exercised.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

DEVICES = ("cpu", "cuda")
PRECISIONS = ("fp32", "bf16")


@dataclass(frozen=True)
class Compute:
    """The device and matmul precision of one agent."""

    device: str = "cpu"
    """A torch device: cpu, cuda or cuda:N."""
    precision: str = "fp32"
    """fp32, or bf16: matrix products in bfloat16 (AMX on CPUs that have it, or a GPU)."""


def capability_error(device: str = "cpu", precision: str = "fp32") -> str | None:
    """Why this machine cannot compute on ``device`` in ``precision`` (one line), or None if it can."""
    kind = device.split(":", 1)[0]
    if kind not in DEVICES or (kind == "cpu" and device != "cpu"):
        return f"device must be cpu, cuda or cuda:N, got {device!r}"
    if precision not in PRECISIONS:
        return f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}"
    if kind == "cuda":
        if not torch.cuda.is_available():
            return f"device {device!r} asked for, but torch sees no CUDA GPU on this machine (use --device cpu)"
        index = int(device.split(":", 1)[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            return f"device {device!r} asked for, but this machine has {torch.cuda.device_count()} CUDA GPU(s)"
        if precision == "bf16" and not torch.cuda.is_bf16_supported():
            return f"precision bf16 asked for, but GPU {torch.cuda.get_device_name(index)!r} has no bfloat16 support"
        return None
    if precision == "bf16" and not cpu_has_bf16():
        return "precision bf16 asked for, but this CPU has no native bfloat16 matrix units (AMX/AVX512-BF16); use fp32"
    return None


def cpu_has_bf16() -> bool:
    """Whether oneDNN runs bf16 matrix products natively on this CPU (AMX or AVX512-BF16)."""
    try:
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def check(compute: Compute, agent: str | None = None, devices: tuple[str, ...] = DEVICES,
          precisions: tuple[str, ...] = PRECISIONS) -> None:
    """Raise ValueError (one line) unless ``compute`` runs here and for this agent."""
    kind = compute.device.split(":", 1)[0]
    if kind in DEVICES and kind not in devices:
        raise ValueError(f"device {compute.device} is not supported by agent {agent!r} (it runs on: "
                         f"{', '.join(devices)})")
    if compute.precision in PRECISIONS and compute.precision not in precisions:
        raise ValueError(f"precision {compute.precision} is not supported by agent {agent!r} "
                         f"(it supports: {', '.join(precisions)})")
    error = capability_error(compute.device, compute.precision)
    if error is not None:
        raise ValueError(error)
