"""The DDPG update with our loss forward against the same update with torchrl's ``DDPGLoss.forward``.

``HERDDPGLoss.forward`` computes torchrl's losses bit for bit (``tests/objectives/test_ddpg_loss.py``)
but calls the four networks on tensors, where torchrl swaps each parameter set into its module per
call and builds the TD target through its value estimator's tensordict plumbing. This measures
what that buys on the production path: ``DDPGAgent.update`` of a FetchPush trainer (3 x 256,
batch 256, a HER batch from its replay), the two forwards alternated round by round on the same
agent and batches, per precision (bf16 only where the CPU runs it natively). Figures are medians
over the rounds; ``ratio_update`` = ours / torchrl's (< 1: ours is faster).

    python benchmarks/ddpg_loss.py [--quick] [--threads N] [--out PATH]

Writes ``benchmarks/results/ddpg_loss.json`` (``--quick``: ``ddpg_loss.quick.json``).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
import types

import torch

from _common import benchmark_parser, machine_info, results_path, set_threads, write_result

N_BATCHES = 20  # distinct replay batches, each cloned per update (update() writes the normalised inputs)


def time_round(fn, batches) -> float:
    """Mean milliseconds of ``fn(batch)`` over one pass through ``batches``."""
    t0 = time.perf_counter()
    for batch in batches:
        fn(batch.clone())
    return (time.perf_counter() - t0) / len(batches) * 1e3


def measure(precision: str, rounds: int, run_dir: str, threads: int | None) -> dict[str, float]:
    from torchrl.objectives import DDPGLoss

    from vds_overhead import make_trainer

    trainer = make_trainer("uniform", run_dir, 2, threads, [], precision=precision)
    try:
        trainer.train(epochs=1)  # fills the replay past a batch, first updates
        agent, loss = trainer.agent, trainer.agent.loss
        batches = [trainer.replay.sample() for _ in range(N_BATCHES)]
        forwards = {
            "": types.MethodType(type(loss).forward, loss),
            "_torchrl": types.MethodType(DDPGLoss.forward, loss),
        }

        def forward_only(batch):
            with torch.no_grad(), agent.autocast():
                loss(batch)

        timings: dict[str, list[float]] = {k: [] for k in ("update", "update_torchrl", "forward", "forward_torchrl")}
        for _ in range(rounds):
            for name, forward in forwards.items():
                loss.forward = forward  # nn.Module.__call__ dispatches to the instance attribute
                timings["update" + name].append(time_round(agent.update, batches))
                normalised = [b.clone() for b in batches]
                for b in normalised:
                    agent.normalize_batch(b)
                timings["forward" + name].append(time_round(forward_only, normalised))
        del loss.forward  # back to the class's forward
    finally:
        trainer.close()
    med = {f"{k}_ms": statistics.median(v) for k, v in timings.items()}
    med["ratio_update"] = med["update_ms"] / med["update_torchrl_ms"]
    med["ratio_forward"] = med["forward_ms"] / med["forward_torchrl_ms"]
    med["saved_ms_per_update"] = med["update_torchrl_ms"] - med["update_ms"]
    return med


def main() -> None:
    args = benchmark_parser("ddpg_loss", __doc__, "3 rounds instead of 15").parse_args()
    set_threads(args.threads)
    os.environ.setdefault("RL_WARNINGS", "0")
    from vds_torchrl.modules.precision import bf16_is_fast

    t_start = time.perf_counter()
    rounds = 3 if args.quick else 15
    precisions = ["fp32", "bf16"] if bf16_is_fast(torch.device("cpu")) else ["fp32"]
    result: dict[str, object] = {"quick": args.quick, "rounds": rounds, "updates_per_round": N_BATCHES}
    with tempfile.TemporaryDirectory() as tmp:
        for precision in precisions:
            result[precision] = measure(precision, rounds, os.path.join(tmp, precision), args.threads)
            r = result[precision]
            print(
                f"{precision}: update {r['update_ms']:.2f} ms with our forward, {r['update_torchrl_ms']:.2f} ms with "
                f"torchrl's (ratio {r['ratio_update']:.2f}); forward alone {r['forward_ms']:.2f} vs "
                f"{r['forward_torchrl_ms']:.2f} ms (ratio {r['ratio_forward']:.2f})"
            )
    result["precisions_skipped"] = [] if "bf16" in precisions else ["bf16"]
    result.update(machine_info())
    result["wall_s"] = time.perf_counter() - t_start
    write_result(result, results_path("ddpg_loss", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()
