"""Data-parallel PPO across processes (DD-PPO style): every rank collects its own experience, gradients
are averaged with one all-reduce per update, so parameters stay identical on all ranks.

Ranks come from ``torchrun`` (``RANK``/``WORLD_SIZE``/``LOCAL_RANK``) or from SLURM (``SLURM_PROCID``/
``SLURM_NTASKS``/``SLURM_LOCALID``, e.g. Hydra's submitit launcher).

Backend (:func:`process_group_backend`): on CUDA ``cpu:gloo,cuda:nccl`` – gradients and parameters
(CUDA tensors) go through NCCL, the float64 step counts and checksums (CPU tensors) through gloo;
NCCL alone cannot reduce CPU tensors. On CPU: gloo.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class DistributedContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @classmethod
    def from_environment(cls, device: torch.device) -> DistributedContext:
        env = os.environ
        if "WORLD_SIZE" in env:
            ctx = cls(int(env.get("RANK", 0)), int(env["WORLD_SIZE"]), int(env.get("LOCAL_RANK", 0)))
        elif int(env.get("SLURM_NTASKS", "1")) > 1:
            ctx = cls(int(env["SLURM_PROCID"]), int(env["SLURM_NTASKS"]), int(env.get("SLURM_LOCALID", 0)))
            env.setdefault("MASTER_ADDR", _slurm_master())
            env.setdefault("MASTER_PORT", "29500")
            env.update(RANK=str(ctx.rank), WORLD_SIZE=str(ctx.world_size), LOCAL_RANK=str(ctx.local_rank))
        else:
            return cls()
        if ctx.enabled and not dist.is_initialized():
            dist.init_process_group(process_group_backend(device), rank=ctx.rank, world_size=ctx.world_size)
        return ctx

    def broadcast_parameters(self, module: torch.nn.Module) -> None:
        """Start every rank from rank 0's parameters."""
        if self.enabled:
            for t in module.state_dict().values():
                dist.broadcast(t, src=0)

    def average_gradients(self, params: list[torch.nn.Parameter]) -> None:
        """Average gradients over ranks in one flat all-reduce (missing grads count as zero)."""
        if not self.enabled:
            return
        grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat)
        flat /= self.world_size
        offset = 0
        for p, g in zip(params, grads):
            n = g.numel()
            p.grad = flat[offset : offset + n].view_as(p).clone()
            offset += n

    def sum(self, value: float) -> float:
        if not self.enabled:
            return value
        t = torch.tensor([float(value)], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t.item())

    def gather_floats(self, value: float) -> list[float]:
        """``value`` from every rank (e.g. a parameter checksum, to check that ranks stayed in sync)."""
        if not self.enabled:
            return [value]
        out = [torch.zeros(1, dtype=torch.float64) for _ in range(self.world_size)]
        dist.all_gather(out, torch.tensor([float(value)], dtype=torch.float64))
        return [float(t.item()) for t in out]

    def close(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


@contextlib.contextmanager
def passive_openmp():
    """``OMP_WAIT_POLICY=PASSIVE`` (unless set) for the processes spawned inside: their OpenMP threads
    sleep while they wait instead of spinning. Two training processes on 2 cores took 169 s for what
    one after the other took in 93 s while their threads spun, 59 s with them passive; ``ranks=2`` on
    81,920 frames 138 s against 62 s (session 33). OpenMP reads it when a process starts, so it is
    set here, before the spawn; a process's results do not depend on it."""
    before = os.environ.get("OMP_WAIT_POLICY")
    os.environ["OMP_WAIT_POLICY"] = before or "PASSIVE"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("OMP_WAIT_POLICY", None)


def launch_local(fn, arg, ranks: int) -> None:
    """Run ``fn(arg)`` in ``ranks`` spawned processes of this machine, each with the environment that
    ``torchrun --nproc_per_node=ranks`` would give it (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and a free
    loopback port) and passive OpenMP threads, and wait for all of them. A rank's exception is raised here."""
    import torch.multiprocessing as mp

    with socket.socket() as s:  # a free port on loopback: the ranks meet there and nowhere else
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with passive_openmp():
        mp.start_processes(_local_rank, args=(fn, arg, ranks, port), nprocs=ranks, join=True, start_method="spawn")


def _local_rank(rank: int, fn, arg, ranks: int, port: int) -> None:
    os.environ.update(
        RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(ranks), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    fn(arg)


def process_group_backend(device: torch.device) -> str:
    """``cpu:gloo,cuda:nccl`` for CUDA training (each tensor's device picks its backend), ``gloo`` on CPU."""
    if torch.device(device).type == "cuda":
        if not dist.is_nccl_available():
            raise RuntimeError("CUDA training across processes needs a torch build with NCCL")
        return "cpu:gloo,cuda:nccl"
    return "gloo"


def _slurm_master() -> str:
    nodes = os.environ.get("SLURM_JOB_NODELIST", "")
    try:
        out = subprocess.run(["scontrol", "show", "hostnames", nodes], capture_output=True, text=True, check=True)
        return out.stdout.split()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        return "127.0.0.1"
