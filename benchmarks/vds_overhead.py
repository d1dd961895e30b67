"""What VDS costs on top of the HER baseline: proposal latency and epoch wall time.

1. ``proposal_ms``: the work the VDS transform adds to one reset of the 2 FetchPush
   training envs (N = 1000 candidates each, K = 3 members, 3 x 256 networks): candidate
   draw, one batched policy + ensemble call on the 2 * 1000 (s0, g) pairs, std, f,
   sampling, goal write-back. Timed on ``VDSGoalTransform._reset`` with a fixed base-env
   reset tensordict, so the simulator's own reset is not counted.
   ``proposal_roofline_ms``: a bare pure-torch forward of the same actor and the same K
   critics (with their input normalisation) on the same 2000 inputs, the faster of a
   Python loop over the K critics and a hand-written stacked ``baddbmm`` forward.
   Calls of the three are interleaved one by one so that load changes on the machine hit
   all of them; the headline numbers are medians (minimums are reported too).
   The reference does the same work as production's forward (the same weights, normaliser
   statistics, inputs, ``no_grad``, threads and process; no optimizer takes part, so the
   optimizer-settings question of ``throughput.py``'s roofline does not arise here) and
   is the faster of two implementations. It leaves out the candidate draw, std, sampling
   and write-back that ``proposal_ms`` counts, so ``proposal_vs_roofline`` errs against us.
2. ``epoch_time_ratio_{paper,light}``: wall time of a FetchPush epoch (50 cycles of
   collect + store + 40 DDPG updates + curriculum training + target update, then 10 test
   rollouts per env) with ``curriculum=vds`` (paper preset: 100 ensemble updates of
   1000 per member per cycle) or ``curriculum=vds_light`` (40 x 256), divided by the same
   with ``curriculum=uniform``. The three trainers run in interleaved rounds in this one
   process; the epoch time is estimated from the measured cycles as
   ``50 * median cycle time + 10 * test-rollout time`` (``--quick``: 2 cycles each, no
   warm-up cycle, and the paper preset with 10 of its 100 ensemble updates per cycle, its
   curriculum time scaled by 10; the full mode runs 15 whole cycles each
   after a warm-up round).

3. ``flop_roofline``: per precision, the two ratios of a loop whose matrix products all ran at the
   rate of a 2048^3 product measured in this run (``flop_roofline_ratios``), one core and two; the
   products' FLOPs (DDPG update, ensemble update, proposal) are counted on the production code path
   as it runs. ``achieved_gflops_per_s``: what the measured loop reached, per kind of update.

``--precision``, ``--compile`` and ``--overlap`` set the trainers' mode (``trainer.overlap``: cycles
timed in a row plus the wait for the episodes in flight, the evaluation apart).

    python benchmarks/vds_overhead.py [--quick] [--threads N] [--out PATH] [--overlap] [--device cuda]

Runs on one torch thread by default (the paper trains on 1 CPU); ``--threads 0`` keeps
torch's default.

Writes ``benchmarks/results/vds_overhead.json`` (``--quick``: ``vds_overhead.quick.json``).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn
from torchrl.envs import TransformedEnv

from _common import (
    benchmark_parser,
    count_matmul_flops,
    gemm_rates,
    machine_info,
    results_path,
    set_threads,
    write_result,
)

ENV_ID, ENV_NAME = "FetchPush-v4", "fetch_push"
NUM_ENVS, N_CANDIDATES, MEMBERS = 2, 1000, 3
N_CYCLES_EPOCH, N_TEST_ROLLOUTS = 50, 10
TARGET_PROPOSAL_VS_ROOFLINE = 1.3
TARGET_RATIO_PAPER, TARGET_RATIO_LIGHT = 2.0, 1.3


def compose_cfg(curriculum: str, overrides: list[str]):
    from vds_torchrl.config import compose_config

    return compose_config([f"env={ENV_NAME}", f"curriculum={curriculum}", "logger=none", *overrides])


# ---------------------------------------------------------------------------- proposal
def linear_stack(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def bare_mlp(layers: list[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
    for i, (w, b) in enumerate(layers):
        x = F.linear(x, w, b)
        if i < len(layers) - 1:
            x = torch.relu(x)
    return x


def make_roofline(agent, ensemble, max_u: float):
    """Two pure-torch forwards of actor + K critics: a loop over critics and a stacked bmm."""
    norm = agent.normalizer.module
    actor = [(m.weight.detach(), m.bias.detach()) for m in linear_stack(agent.actor.module)]
    critics = [[(m.weight.detach(), m.bias.detach()) for m in linear_stack(ensemble.member(e))] for e in range(MEMBERS)]
    stacked = [
        (torch.stack([c[i][0].t() for c in critics]).contiguous(), torch.stack([c[i][1] for c in critics]).unsqueeze(1))
        for i in range(len(critics[0]))
    ]
    en = ensemble.normalizer
    o_mean, o_std = en.obs.mean.unsqueeze(1), en.obs.std.unsqueeze(1)
    g_mean, g_std = en.goal.mean.unsqueeze(1), en.goal.std.unsqueeze(1)
    clip, clip_obs = en.obs.clip, en.clip_obs

    def policy(obs, goal):
        x = torch.cat([norm.obs(obs.clamp(-clip_obs, clip_obs)), norm.goal(goal.clamp(-clip_obs, clip_obs))], -1)
        return max_u * torch.tanh(bare_mlp(actor, x))

    def member_inputs(obs, goal):
        o = ((obs.clamp(-clip_obs, clip_obs) - o_mean) / o_std).clamp(-clip, clip)
        g = ((goal.clamp(-clip_obs, clip_obs) - g_mean) / g_std).clamp(-clip, clip)
        return o, g  # [K, B, .]

    @torch.no_grad()
    def loop(obs, goal):
        u = policy(obs, goal) / max_u
        o, g = member_inputs(obs, goal)
        return torch.stack([bare_mlp(critics[e], torch.cat([o[e], g[e], u], -1)) for e in range(MEMBERS)])

    @torch.no_grad()
    def bmm(obs, goal):
        u = policy(obs, goal) / max_u
        o, g = member_inputs(obs, goal)
        x = torch.cat([o, g, u.expand(MEMBERS, *u.shape)], -1)
        for i, (w, b) in enumerate(stacked):
            x = torch.baddbmm(b, x, w)
            if i < len(stacked) - 1:
                x = torch.relu(x)
        return x

    return loop, bmm


def bench_proposal(n_calls: int, device: str = "cpu", precision: str = "fp32") -> dict:
    from vds_torchrl.curriculum.vds import VDSGoalTransform
    from vds_torchrl.envs.factory import make_env
    from vds_torchrl.keys import DEFAULT_KEYS as K
    from vds_torchrl.modules.ensemble import EnsembleQFunction
    from vds_torchrl.modules.precision import resolve_precision
    from vds_torchrl.trainers.builders import make_agent

    torch.manual_seed(0)
    cfg = compose_cfg("vds", [f"device={device}"])
    env = make_env(ENV_ID, num_envs=NUM_ENVS, seed=0, device=device)
    agent = make_agent(cfg, env, 0.98, torch.device(device))
    a = cfg.algo
    ensemble = EnsembleQFunction(
        env.observation_dim, env.goal_dim, env.action_dim, env.max_action, MEMBERS, a.hidden, a.layers
    ).to(device)
    # non-trivial normaliser statistics, as after some training
    obs = torch.randn(MEMBERS, 500, env.observation_dim, device=device) * 0.1 + 1.0
    goal = torch.randn(MEMBERS, 500, env.goal_dim, device=device) * 0.1 + 1.0
    ensemble.normalizer.update(obs, goal)
    agent.normalizer.module.update(obs[0], goal[0])
    autocast = resolve_precision(precision, torch.device(device))  # the proposal's and its reference's
    transform = VDSGoalTransform(ensemble, agent.policy, N_CANDIDATES, autocast=autocast)
    tenv = TransformedEnv(env, transform)
    reset_td = env.reset()
    source = reset_td.empty()
    # the roofline's inputs: the same 2 x 1000 (s0, g) pairs the proposal scores
    cand = env.sample_goal_candidates(N_CANDIDATES)
    s0 = reset_td[K.observation].unsqueeze(1).expand(-1, N_CANDIDATES, -1).reshape(-1, env.observation_dim)
    g = cand.reshape(-1, env.goal_dim)
    loop_plain, bmm_plain = make_roofline(agent, ensemble, env.max_action)

    def loop(obs, goal):
        with autocast():
            return loop_plain(obs, goal).float()

    def bmm(obs, goal):
        with autocast():
            return bmm_plain(obs, goal).float()

    # sanity: all three compute the same Q values (bf16: to its 8-bit mantissa, Q values in [-50, 0])
    with torch.no_grad(), autocast():
        td = TensorDict({K.observation: s0, K.desired_goal: g}, [s0.shape[0]])
        q = ensemble(s0, g, agent.policy(td)[K.action])
    tol = {"rtol": 1e-4, "atol": 1e-4} if autocast.dtype is None else {"rtol": 5e-2, "atol": 5e-2}
    torch.testing.assert_close(loop(s0, g), q, **tol)
    torch.testing.assert_close(bmm(s0, g), q, **tol)

    fns = {
        "proposal": lambda: transform._reset(source, reset_td.clone()),
        "roofline_loop": lambda: loop(s0, g),
        "roofline_bmm": lambda: bmm(s0, g),
    }
    for fn in fns.values():  # warm-up (allocator, MKL/oneDNN kernels)
        for _ in range(3):
            fn()
    times = interleaved_ms(fns, n_calls, device)
    tenv.close()
    std_mean_us = bench_member_std_mean(torch.randn(MEMBERS, NUM_ENVS, N_CANDIDATES, device=device), n_calls)
    flops = count_matmul_flops(fns["proposal"])
    med = {k: statistics.median(v) for k, v in times.items()}
    mins = {k: min(v) for k, v in times.items()}
    roof = min(med["roofline_loop"], med["roofline_bmm"])
    return {
        "proposal_ms": med["proposal"],
        "proposal_roofline_ms": roof,
        "proposal_vs_roofline": med["proposal"] / roof,
        "proposal_gflop": flops / 1e9,
        "proposal_detail_ms": {"median": med, "min": mins, "calls": n_calls},
        "member_std_mean_us": std_mean_us,
    }


def bench_member_std_mean(q: torch.Tensor, n_calls: int) -> dict[str, float]:
    """Median microseconds of the proposal's std and mean over members: ours (two passes) and torch.std_mean."""
    from vds_torchrl.curriculum.vds_proposal import member_std_mean

    fns = {"ours": lambda: member_std_mean(q), "torch_std_mean": lambda: torch.std_mean(q, dim=0, correction=0)}
    out = {k: statistics.median(v) * 1e3 for k, v in interleaved_ms(fns, 3 * n_calls, q.device.type).items()}
    out["ratio"] = out["ours"] / out["torch_std_mean"]
    return out


def interleaved_ms(fns: dict, n_calls: int, device: str) -> dict[str, list[float]]:
    """Milliseconds of each of ``fns`` per call, the functions taking turns ``n_calls`` times."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(n_calls):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            if device != "cpu":  # CUDA kernels run asynchronously: time them to completion
                torch.cuda.synchronize()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return times


# ---------------------------------------------------------------------------- epoch time
def make_trainer(
    curriculum: str,
    run_dir: str,
    n_cycles: int,
    threads: int | None,
    extra: list[str],
    precision: str = "fp32",
    compile: bool = False,
    overlap: bool = False,
    device: str = "cpu",
):
    from vds_torchrl.trainers import Trainer

    overrides = [
        *extra,
        f"trainer.precision={precision}",
        f"trainer.compile={compile}",
        f"trainer.overlap={overlap}",
        f"device={device}",
        "seed=0",
        f"trainer.n_cycles={n_cycles}",
        "trainer.n_epochs=1000",
        "trainer.n_test_rollouts=1",
        "trainer.progress_bar=false",
        "trainer.checkpoint_every=0",
    ]
    if threads:
        overrides.append(f"trainer.num_threads={threads}")
    return Trainer(compose_cfg(curriculum, overrides), run_dir, callbacks=[])  # the loop alone, no checkpoints


def overlapped_epoch(trainer, n_cycles: int) -> dict[str, float]:
    """``n_cycles`` cycles of a ``trainer.overlap`` run and one evaluation, as an epoch's ``time/*`` metrics.

    Timed as cycles in a row plus the wait for the episodes the last one started, with the evaluation
    apart: through ``train()`` the worker would step one cycle's episodes during the evaluation, which
    the cycle sum would not count.
    """
    from vds_torchrl.trainers.state import EpochProgress

    trainer.collector.wait()
    progress = EpochProgress()
    for _ in range(n_cycles):
        trainer.run_cycle(progress)
    t0 = time.perf_counter()
    trainer.collector.wait()
    t1 = time.perf_counter()
    trainer.evaluate()
    metrics = dict(progress.times)
    metrics["time/collect_s"] += t1 - t0
    metrics["time/eval_s"] = time.perf_counter() - t1
    return metrics


def bench_epochs(
    rounds: int,
    n_cycles: int,
    threads: int | None,
    paper_update_scale: int = 1,
    warmup: bool = True,
    precision: str = "fp32",
    compile: bool = False,
    overlap: bool = False,
    device: str = "cpu",
) -> dict:
    """Interleaved cycles of the three curricula; ``paper_update_scale > 1`` runs the paper preset with
    ``1 / scale`` of its ensemble updates and multiplies its curriculum time back (each update costs the
    same: fixed batch size, whatever the buffer holds). Only the part above uniform's curriculum time of
    the same round is multiplied: the DDPG target update shares that timer and does not scale; VDS's own
    per-cycle extras (normaliser sample, one ensemble target update) are, which overstates it slightly."""
    names = {"uniform": "uniform", "paper": "vds", "light": "vds_light"}
    extra = {k: [] for k in names}
    scale = {k: 1 for k in names}
    if paper_update_scale > 1:
        extra["paper"] = [f"curriculum.ensemble_n_batches={100 // paper_update_scale}"]
        scale["paper"] = paper_update_scale
    with tempfile.TemporaryDirectory() as tmp:
        trainers = {
            k: make_trainer(c, os.path.join(tmp, k), n_cycles, threads, extra[k], precision, compile, overlap, device)
            for k, c in names.items()
        }
        for t in trainers.values() if warmup else ():  # warm-up round (first-call costs, buffer fill)
            t.train(epochs=1)[-1]
        cycle_s: dict[str, list[float]] = {k: [] for k in trainers}
        eval_s: dict[str, list[float]] = {k: [] for k in trainers}
        parts: dict[str, dict[str, list[float]]] = {
            k: {"collect": [], "update": [], "curriculum": []} for k in trainers
        }
        for _ in range(rounds):
            for k, t in trainers.items():
                m = overlapped_epoch(t, n_cycles) if overlap else t.train(epochs=1)[-1]
                if k == "uniform":  # first in each round: the fixed part of every curriculum's timer
                    fixed = m["time/curriculum_s"]
                m["time/curriculum_s"] = fixed + (m["time/curriculum_s"] - fixed) * scale[k]
                c = m["time/collect_s"] + m["time/update_s"] + m["time/curriculum_s"]
                cycle_s[k].append(c / n_cycles)
                eval_s[k].append(m["time/eval_s"])  # one test rollout of the NUM_ENVS eval envs
                for p in parts[k]:
                    parts[k][p].append(m[f"time/{p}_s"] / n_cycles)
        update_gflop = counted_update_gflop(trainers, scale["paper"])
        for t in trainers.values():
            t.close()
    # evaluation is the same for every curriculum (uniform goals, no ensemble): one pooled estimate
    eval_one = statistics.median([v for vs in eval_s.values() for v in vs])
    epoch = {k: N_CYCLES_EPOCH * statistics.median(v) + N_TEST_ROLLOUTS * eval_one for k, v in cycle_s.items()}
    return {
        "epoch_time_ratio_paper": epoch["paper"] / epoch["uniform"],
        "epoch_time_ratio_light": epoch["light"] / epoch["uniform"],
        "epoch_s_estimate": epoch,
        "cycle_s_median": {k: statistics.median(v) for k, v in cycle_s.items()},
        "cycle_parts_s_median": {k: {p: statistics.median(v) for p, v in d.items()} for k, d in parts.items()},
        "test_rollout_s": eval_one,
        "measured_cycles_per_curriculum": rounds * n_cycles,
        "update_gflop": update_gflop,
        "paper_update_scale": paper_update_scale,
    }


def counted_update_gflop(trainers: dict, paper_update_scale: int) -> dict[str, float]:
    """Matrix-product GFLOP of one production update, counted as it runs: the DDPG update (``ddpg``, the
    uniform trainer's) and the ensemble's update of all K members (``paper``, ``light``), each with the
    updates per cycle that multiply it (``n_*``). Run after the timing: it steps the optimisers once more."""
    uni = trainers["uniform"]
    out = {
        "ddpg": count_matmul_flops(lambda: uni.agent.update(uni.replay.sample())) / 1e9,
        "n_ddpg": uni.cfg.algo.n_batches,
    }
    for name in ("paper", "light"):
        cur, replay = trainers[name].curriculum, trainers[name].replay
        batch = cur._sample(replay, torch.arange(len(replay)), cur.batch_size)
        out[name] = count_matmul_flops(lambda c=cur, b=batch: c._losses(b)["loss_value"].backward()) / 1e9
        cur.optimizer.zero_grad(set_to_none=True)
        out[f"n_{name}"] = cur.n_batches * (paper_update_scale if name == "paper" else 1)  # the preset's own
    return out


def flop_roofline_ratios(epochs: dict, proposal_gflop: float, gflops_per_s: float) -> dict[str, float]:
    """``epoch_time_ratio_{paper,light}`` of a loop whose matrix products all ran at the large-GEMM rate.

    Updates and proposal cost their counted FLOPs at the rate of a 2048^3 product; collection and test
    rollouts keep their measured times (production's, which only lengthens the HER epoch of the
    denominator). If every kind of update ran at one same fraction of the rate, the ratio would only be
    higher (it grows as the fraction falls), so a target below these figures is out of reach here unless
    the HER updates run at a lower fraction of the rate than the ensemble's. ``serial``: one core does
    everything, as in every mode but overlap. ``two_cores``: each cycle's collection (with the proposal),
    DDPG updates and ensemble updates split ideally over two cores, for VDS and for HER alike: a cycle
    takes at least half its work and at least its longest piece.
    """
    u = epochs["update_gflop"]
    collect = epochs["cycle_parts_s_median"]["uniform"]["collect"]
    tests = N_TEST_ROLLOUTS * epochs["test_rollout_s"]
    ddpg = u["n_ddpg"] * u["ddpg"] / gflops_per_s
    proposal = proposal_gflop / gflops_per_s  # one reset of the training envs per cycle

    def epoch(pieces: list[float], cores: int) -> float:
        cycle = sum(pieces) if cores == 1 else max(sum(pieces) / 2, *pieces)
        return N_CYCLES_EPOCH * cycle + tests

    out = {}
    for cores, mode in ((1, "serial"), (2, "two_cores")):
        her = epoch([collect, ddpg], cores)
        for name in ("paper", "light"):
            ensemble = u[f"n_{name}"] * u[name] / gflops_per_s
            out[f"epoch_time_ratio_{name}_{mode}"] = epoch([collect + proposal, ddpg, ensemble], cores) / her
    return out


def gemm_rate_needed(epochs: dict, proposal_gflop: float, name: str, target: float) -> float:
    """GFLOP/s at which the serial ``flop_roofline_ratios`` of ``name`` would equal ``target``.

    Solves ``50 (c + (d + e + p) / R) + T = target * (50 (c + d / R) + T)`` for ``R``: collection ``c`` and
    test rollouts ``T`` at their measured times, ``d``, ``e``, ``p`` the counted GFLOP per cycle of the DDPG
    updates, the ensemble's updates and the proposal.
    """
    u = epochs["update_gflop"]
    fixed = (
        epochs["cycle_parts_s_median"]["uniform"]["collect"]
        + N_TEST_ROLLOUTS * epochs["test_rollout_s"] / N_CYCLES_EPOCH
    )
    d, e = u["n_ddpg"] * u["ddpg"], u[f"n_{name}"] * u[name]
    return max(0.0, (e + proposal_gflop - (target - 1) * d) / ((target - 1) * fixed))  # 0: met at any rate


def main() -> None:
    # threads 1 by default: the paper's 1-CPU setting, immune to OpenMP oversubscription on a shared machine
    parser = benchmark_parser("vds_overhead", __doc__, "few calls and cycles (under a minute)")
    parser.add_argument(
        "--precision",
        default="fp32",
        choices=["fp32", "bf16"],
        help="trainer.precision of the epoch ratios and of the proposal (and its reference)",
    )
    parser.add_argument("--compile", action="store_true", help="trainer.compile=true for the epoch ratios")
    parser.add_argument("--overlap", action="store_true", help="trainer.overlap=true for the epoch ratios")
    parser.add_argument("--device", default="cpu", help="device of the trainers and the proposal (default cpu)")
    args = parser.parse_args()
    set_threads(args.threads)
    load_start = os.getloadavg()[0]
    t0 = time.perf_counter()
    proposal = bench_proposal(n_calls=10 if args.quick else 100, device=args.device, precision=args.precision)
    print(
        f"proposal {proposal['proposal_ms']:.1f} ms per reset (2 envs x {N_CANDIDATES} candidates, K={MEMBERS}); "
        f"roofline {proposal['proposal_roofline_ms']:.1f} ms; ratio {proposal['proposal_vs_roofline']:.2f} "
        f"(target <= {TARGET_PROPOSAL_VS_ROOFLINE}); its std and mean over members "
        f"{proposal['member_std_mean_us']['ours']:.0f} us against torch.std_mean's "
        f"{proposal['member_std_mean_us']['torch_std_mean']:.0f}",
        flush=True,
    )
    rounds, n_cycles, scale = (2, 1, 10) if args.quick else (3, 5, 1)
    epochs = bench_epochs(
        rounds,
        n_cycles,
        args.threads or None,
        paper_update_scale=scale,
        warmup=not args.quick,
        precision=args.precision,
        compile=args.compile,
        overlap=args.overlap,
        device=args.device,
    )
    print(
        f"epoch time vs uniform: paper preset x{epochs['epoch_time_ratio_paper']:.2f}, "
        f"light preset x{epochs['epoch_time_ratio_light']:.2f} "
        f"(estimated epochs {', '.join(f'{k} {v:.1f} s' for k, v in epochs['epoch_s_estimate'].items())})",
        flush=True,
    )
    gemm = {p: rate / 1e9 for p, rate in gemm_rates(args.device).items()}
    roofline = {
        p: {"gemm_gflops_per_s": rate, **flop_roofline_ratios(epochs, proposal["proposal_gflop"], rate)}
        for p, rate in gemm.items()
    }
    # the GEMM rate at which a serial loop at that rate would meet each target
    roofline["gemm_gflops_per_s_needed"] = {
        name: gemm_rate_needed(epochs, proposal["proposal_gflop"], name, target)
        for name, target in (("paper", TARGET_RATIO_PAPER), ("light", TARGET_RATIO_LIGHT))
    }
    u = epochs["update_gflop"]
    parts = epochs["cycle_parts_s_median"]
    # what the loop reached, in the run's precision: counted GFLOP over the timed part (its sampling included)
    achieved = {
        "ddpg_updates": u["n_ddpg"] * u["ddpg"] / parts["uniform"]["update"],
        "ensemble_paper": u["n_paper"] * u["paper"] / parts["paper"]["curriculum"],
        "ensemble_light": u["n_light"] * u["light"] / parts["light"]["curriculum"],
    }
    print(
        f"counted GFLOP per cycle: DDPG {u['n_ddpg']} x {u['ddpg']:.3f}, ensemble paper {u['n_paper']} x "
        f"{u['paper']:.3f}, light {u['n_light']} x {u['light']:.3f}; proposal {proposal['proposal_gflop']:.3f}",
        flush=True,
    )
    for p, r in roofline.items():
        if p == "gemm_gflops_per_s_needed":
            continue
        print(
            f"ratios at the GEMM rate ({p}, GEMM {r['gemm_gflops_per_s']:.0f} GFLOP/s): paper x"
            f"{r['epoch_time_ratio_paper_serial']:.2f} serial / x{r['epoch_time_ratio_paper_two_cores']:.2f} "
            f"two cores (target <= {TARGET_RATIO_PAPER}), light x{r['epoch_time_ratio_light_serial']:.2f} / "
            f"x{r['epoch_time_ratio_light_two_cores']:.2f} (target <= {TARGET_RATIO_LIGHT})",
            flush=True,
        )
    need = roofline["gemm_gflops_per_s_needed"]
    print(
        f"a serial loop at the GEMM rate meets the targets from {need['paper']:.0f} GFLOP/s (paper) and "
        f"{need['light']:.0f} GFLOP/s (light)",
        flush=True,
    )
    print(
        f"reached ({args.precision}): "
        + ", ".join(
            f"{k} {v:.0f} GFLOP/s ({v / gemm[args.precision]:.2f} of the GEMM rate)" for k, v in achieved.items()
        ),
        flush=True,
    )
    result = {
        "proposal_ms": proposal["proposal_ms"],
        "proposal_roofline_ms": proposal["proposal_roofline_ms"],
        "proposal_vs_roofline": proposal["proposal_vs_roofline"],
        "target_proposal_vs_roofline": TARGET_PROPOSAL_VS_ROOFLINE,
        "member_std_mean_us": proposal["member_std_mean_us"],  # ours against torch.std_mean, same run
        "epoch_time_ratio_paper": epochs["epoch_time_ratio_paper"],
        "epoch_time_ratio_light": epochs["epoch_time_ratio_light"],
        "target_epoch_time_ratio_paper": TARGET_RATIO_PAPER,
        "target_epoch_time_ratio_light": TARGET_RATIO_LIGHT,
        # the two ratios of a loop at the GEMM rate of each precision (flop_roofline_ratios)
        "flop_roofline": roofline,
        "achieved_gflops_per_s": achieved,  # in the run's precision, against flop_roofline[precision]
        "detail": {
            **proposal["proposal_detail_ms"],
            **{k: v for k, v in epochs.items() if not k.startswith("epoch_time")},
        },
        "quick": args.quick,
        "precision": args.precision,  # of the epoch ratios and of the proposal and its reference
        "compile": args.compile,  # trainer.compile of the epoch ratios
        "overlap": args.overlap,  # trainer.overlap of the epoch ratios
        "device": args.device,
        "env": ENV_ID,
        "num_envs": NUM_ENVS,
        "n_candidates": N_CANDIDATES,
        "ensemble_size": MEMBERS,
        **machine_info(),
        "load_average_start": load_start,
        "load_average_end": os.getloadavg()[0],
        "wall_s": time.perf_counter() - t0,
    }
    write_result(result, results_path("vds_overhead", args.quick, args.out), args.quick)
    print(f"in {result['wall_s']:.0f} s; load average {load_start:.1f} -> {result['load_average_end']:.1f}")


if __name__ == "__main__":
    main()
