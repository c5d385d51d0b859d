"""What the CPU can do, detected rather than assumed (hosts differ: AVX2 only, AVX-512, AMX).

Training picks its precision from it (``precision: auto``) and every benchmark line names
the CPU it ran on (:func:`cpu_description`), so figures of different hosts are never
compared blindly.
"""

from __future__ import annotations

import contextlib
import functools
import platform
from collections.abc import Iterator
from pathlib import Path

import torch

__all__ = [
    "RELEVANT_FLAGS",
    "cpu_description",
    "cpu_flags",
    "has_native_bfloat16",
    "intra_op_threads",
]

#: The instruction-set flags the project's speed depends on.
RELEVANT_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")
_NATIVE_BF16 = {"avx512_bf16", "amx_bf16"}


@functools.cache
def cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> frozenset[str]:
    """The CPU's feature flags (Linux's ``/proc/cpuinfo``; empty where it is not readable).

    Examples:
        >>> "avx2" in cpu_flags() or not cpu_flags()
        True
    """
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return frozenset()
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    return frozenset(line.partition(":")[2].split())


def has_native_bfloat16(flags: frozenset[str] | None = None) -> bool:
    """Whether the CPU has bfloat16 units (AVX512-BF16 or AMX); elsewhere bfloat16 is emulated.

    Args:
        flags: the CPU flags (default: :func:`cpu_flags`).

    Examples:
        >>> has_native_bfloat16(frozenset({"avx2"})), has_native_bfloat16(frozenset({"amx_bf16"}))
        (False, True)
    """
    return bool(_NATIVE_BF16 & (cpu_flags() if flags is None else flags))


@functools.cache
def cpu_description() -> dict[str, object]:
    """The CPU's model, torch's kernel level and the relevant flags, for benchmark lines.

    Examples:
        >>> sorted(cpu_description())
        ['cpu_capability', 'cpu_flags', 'cpu_model']
    """
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.partition(":")[2].strip()
                break
    except OSError:
        pass
    flags = cpu_flags()
    return {
        "cpu_model": model,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_flags": [flag for flag in RELEVANT_FLAGS if flag in flags],
    }


@contextlib.contextmanager
def intra_op_threads(threads: int) -> Iterator[None]:
    """Run a block with torch's intra-op thread count set to ``threads``, then restore it.

    For per-step work on small tensors, whose speed must not depend on what the
    caller set: at two threads on a loaded 2-core machine the map Transform's
    top-down took 316 ms against 15-18 ms at one. Switching costs about 0.4 us.

    Args:
        threads: the intra-op threads inside the block (at least 1).

    Raises:
        ValueError: for fewer than one thread.

    Examples:
        >>> before = torch.get_num_threads()
        >>> with intra_op_threads(1):
        ...     torch.get_num_threads()
        1
        >>> torch.get_num_threads() == before
        True
    """
    if int(threads) < 1:
        raise ValueError(f"threads must be at least 1, got {threads!r}")
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(before)
