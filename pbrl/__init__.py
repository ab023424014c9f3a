"""pbrl: promptable robot behaviours (Promptable Behaviors, CVPR 2024) on ManiSkill/SAPIEN + TorchRL."""

__version__ = "0.1.0"
