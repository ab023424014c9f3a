"""pbrl: promptable robot behaviours (Promptable Behaviors, CVPR 2024) on ManiSkill/SAPIEN + TorchRL."""

from pbrl.kernels import pin_cpu_kernels

pin_cpu_kernels()  # before torch runs a kernel: the same bytes on AVX2 and AVX-512 machines (pbrl/kernels.py)

__version__ = "0.1.0"
