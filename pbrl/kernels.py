"""Pin the CPU kernels' instruction set, so that a run trains the same bytes on any x86-64 with AVX2.

torch (ATen), MKL and oneDNN each pick their vector code at run time from the CPU: on a machine with
AVX-512 they run other kernels than on one with AVX2 only, and the same seed and config then train
other bytes (docs/training.md, "Run directory"). Capping all three at AVX2, which nearly every x86-64
of the last decade has, makes the dispatch the same on both kinds of machine; on an AVX2 machine it
changes nothing (it is what they pick there), on an AVX-512 one it costs some speed.

The caps are environment variables that each library reads once, at its first kernel, so they are set
when ``pbrl`` is imported (before it imports torch) and only where the user has not set them:
``ATEN_CPU_CAPABILITY``, ``MKL_ENABLE_INSTRUCTIONS``, ``ONEDNN_MAX_CPU_ISA``. ``PBRL_PORTABLE_KERNELS=0``
turns this off. A process that ran torch kernels before importing ``pbrl`` keeps what torch chose;
every checkpoint records the capability that torch reports (``software.cpu_capability``).
"""

from __future__ import annotations

import os
import platform

CAPS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2"}


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            line = next((line for line in f if line.startswith("flags")), "")
    except OSError:
        return set()
    return set(line.split(":", 1)[-1].split())


def pin_cpu_kernels(environ=os.environ, flags: set[str] | None = None, machine: str | None = None) -> dict:
    """Set the AVX2 caps in ``environ`` where unset; returns what was set (empty where nothing was: turned
    off, not an x86-64, or a CPU without AVX2 and FMA, which then keeps its own dispatch)."""
    if environ.get("PBRL_PORTABLE_KERNELS", "1").strip().lower() in ("0", "false", "no", "off"):
        return {}
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return {}
    if not {"avx2", "fma"} <= (_cpu_flags() if flags is None else flags):
        return {}
    done = {}
    for key, value in CAPS.items():
        if key not in environ:
            environ[key] = value
            done[key] = value
    return done


def kernel_settings() -> dict:
    """The dispatch caps in effect in this process (for the checkpoint's software record)."""
    return {key: os.environ.get(key) for key in (*CAPS, "PBRL_PORTABLE_KERNELS")}
