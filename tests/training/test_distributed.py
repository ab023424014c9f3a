"""DD-PPO's collectives on CPU tensors through gloo, with two real processes: the same path the
step counts and checksums take beside NCCL on GPUs (``cpu:gloo,cuda:nccl``)."""

import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from pbrl.training.distributed import DistributedContext, process_group_backend


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, out):
    os.environ.update(
        RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    torch.manual_seed(rank)
    ctx = DistributedContext.from_environment(torch.device("cpu"))
    model = torch.nn.Linear(3, 2)
    ctx.broadcast_parameters(model)  # every rank starts from rank 0's parameters
    params = list(model.parameters())
    model.weight.grad = torch.full_like(model.weight, float(rank + 1))
    model.bias.grad = None  # a missing grad counts as zero
    ctx.average_gradients(params)
    # plain lists, not tensors: a tensor in a queue is read through the sender's file descriptor, which
    # is gone once this process has exited (a race the parent loses on a loaded machine)
    out.put(
        (
            rank,
            model.weight.detach().tolist(),
            model.weight.grad.tolist(),
            model.bias.grad.tolist(),
            ctx.sum(rank + 1.5),
            ctx.gather_floats(float(rank)),
        )
    )
    ctx.close()


def test_backend_choice():
    assert process_group_backend(torch.device("cpu")) == "gloo"
    if torch.distributed.is_nccl_available():
        assert process_group_backend(torch.device("cuda")) == "cpu:gloo,cuda:nccl"
    else:
        with pytest.raises(RuntimeError, match="NCCL"):
            process_group_backend(torch.device("cuda"))


def test_cpu_tensor_collectives_across_two_processes():
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    port = _free_port()
    procs = [ctx.Process(target=_worker, args=(r, 2, port, out)) for r in range(2)]
    [p.start() for p in procs]
    results = sorted(out.get(timeout=120) for _ in procs)
    [p.join(30) for p in procs]
    assert all(p.exitcode == 0 for p in procs)
    (_, w0, g0, b0, s0, all0), (_, w1, g1, b1, s1, all1) = results
    w0, g0, b0, w1, g1, b1 = (torch.tensor(x) for x in (w0, g0, b0, w1, g1, b1))
    assert torch.equal(w0, w1)  # broadcast from rank 0
    assert torch.allclose(g0, torch.full_like(g0, 1.5)) and torch.equal(g0, g1)  # mean of 1 and 2
    assert torch.equal(b0, torch.zeros(2)) and torch.equal(b1, torch.zeros(2))
    assert s0 == s1 == 1.5 + 2.5
    assert all0 == all1 == [0.0, 1.0]
