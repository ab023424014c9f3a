"""pbrl/kernels.py: the AVX2 caps on torch's, MKL's and oneDNN's kernel dispatch, set at import."""

import subprocess
import sys

import pytest

from pbrl.kernels import CAPS, _cpu_flags, pin_cpu_kernels

AVX2 = {"avx2", "fma", "sse4_2"}


def test_caps_are_set_only_where_unset_and_only_on_avx2_x86():
    env = {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"}  # the user's own setting stays
    done = pin_cpu_kernels(env, flags=AVX2, machine="x86_64")
    assert env == {**CAPS, "MKL_ENABLE_INSTRUCTIONS": "SSE4_2"}
    assert done == {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
    assert pin_cpu_kernels(env, flags=AVX2, machine="x86_64") == {}  # a second import changes nothing
    for off in ("0", "false", "OFF"):
        env = {"PBRL_PORTABLE_KERNELS": off}
        assert pin_cpu_kernels(env, flags=AVX2, machine="x86_64") == {} and env == {"PBRL_PORTABLE_KERNELS": off}
    assert pin_cpu_kernels({}, flags=AVX2, machine="aarch64") == {}  # not an x86-64: its own dispatch
    assert pin_cpu_kernels({}, flags={"sse4_2", "avx"}, machine="x86_64") == {}  # no AVX2: its own dispatch


@pytest.mark.skipif(not {"avx2", "fma"} <= _cpu_flags(), reason="the cap only applies on an AVX2 CPU")
def test_importing_pbrl_caps_torchs_dispatch_unless_the_user_chose():
    """In a fresh process, torch dispatches to what pbrl's import capped it to (AVX2 where the CPU has
    more); a capability the user set, or PBRL_PORTABLE_KERNELS=0, wins."""
    code = "import pbrl, torch; print(torch.backends.cpu.get_cpu_capability())"

    def capability(**env):
        import os

        full = {k: v for k, v in os.environ.items() if k not in CAPS and k != "PBRL_PORTABLE_KERNELS"}
        out = subprocess.run([sys.executable, "-c", code], env={**full, **env}, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert capability() == "AVX2"
    assert capability(ATEN_CPU_CAPABILITY="default") == "DEFAULT"
    native = capability(PBRL_PORTABLE_KERNELS="0")
    assert native in ("AVX2", "AVX512")  # what this CPU picks without the cap
