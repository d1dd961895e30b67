"""Training-loop env steps per second on FetchPush-v4, beside its roofline and SB3.

Schedule (Baselines HER): 2 envs, cycles of 100 env steps (one 50-step episode per
env) followed by 40 DDPG updates of batch 256 and one target update. Measured in one
process, in interleaved rounds so that a load change on the machine hits all of them:

* ``ours``: ``Trainer(cfg, callbacks=[]).train(epochs=1)``, the loop ``vds-train`` runs
  (env=fetch_push, uniform curriculum, torchrl collector); the rate counts the cycles only
  (collect + store + updates + target update, from the trainer's ``time/*`` metrics), not the
  epoch's evaluation rollouts (reported apart).
* ``roofline``: the unwrapped gymnasium-robotics env's ``step`` with random actions
  (``t_env``) and one DDPG update written directly in torch on the same networks
  (3 x 256 actor and critic, batch 256, clipped TD target from target nets, action L2,
  input normaliser; ``t_update``): ``roofline = 100 / (100 * t_env + 40 * t_update)``.
  Its optimizers are built with the production agent's own settings (one Adam each for
  actor and critic, ``fused=True`` as in ``DDPGAgent``; copied from the trainer's optimizers,
  recorded under ``roofline_optimizer``), so the roofline's update is the same work as ours.
  The same roofline with torch's default (unfused) Adam is reported beside it
  (``roofline_default_adam_env_steps_per_s``, ``ratio_vs_roofline_default_adam``): a roofline
  with a slower optimizer than production's would overstate ``ratio_vs_roofline``.
* ``sb3`` (when stable-baselines3 is importable): DDPG + HerReplayBuffer (future,
  n_sampled_goal=4), net_arch [256, 256, 256], batch 256, train_freq 100 steps with
  40 gradient steps, 1 env, for as many env steps as ours per round.

Rates are medians over rounds; ratios are medians of the within-round ratios;
``best_of_rounds`` keeps the fastest round of each (the least disturbed by other load).
The same figures from process CPU time are under ``cpu_time``: on a shared machine with
torch at one thread they do not count the time other processes took. ``breakdown``
splits a cycle of ours into collect (policy + env plumbing, with the simulator's
share), store, sample, update, target/curriculum and other, from timers wrapped around
the trainer's own methods; ``profile_top`` lists the top functions of a cProfile of a
few cycles.

    python benchmarks/throughput.py [--quick] [--threads N] [--no-sb3] [--out PATH]

Writes ``benchmarks/results/throughput.json`` (``--quick``: ``throughput.quick.json``), with
the machine's torch version, CPU capability, core and thread counts.
"""

from __future__ import annotations

import copy
import cProfile
import os
import pstats
import statistics
import tempfile
import time
from collections import defaultdict

import numpy as np
import torch
from torch import nn

from _common import benchmark_parser, gemm_rates, machine_info, results_path, set_threads, write_result

ENV_ID = "FetchPush-v4"
T = 50
NUM_ENVS = 2
STEPS_PER_CYCLE = NUM_ENVS * T  # 100
UPDATES_PER_CYCLE = 40
BATCH = 256
HIDDEN, LAYERS = 256, 3
TARGET_VS_SB3 = 2.0  # fp32 eager (the architecture issue's)
# issue 13's, for the fastest mode: ours / SB3 and ours / the FLOP roofline of the mode's precision
TARGET_MODE_VS_SB3, TARGET_MODE_VS_FLOP_ROOFLINE = 3.0, 0.8
# modes measured: trainer.precision, "+compile" adds trainer.compile=true, "+overlap" trainer.overlap=true
MODES = ("fp32", "bf16", "fp32+compile", "bf16+compile", "fp32+overlap", "bf16+overlap")
# other backbones, each with its own preset's settings (SAC: the paper's batch 1000), fp32, same schedule
ALGOS = ("td3_her", "sac_her")
TARGET_VS_ROOFLINE = 0.8
PARTS = ("collect", "store", "sample", "update", "target_and_curriculum", "other")


# ---------------------------------------------------------------------------- helpers
class Timers:
    """Wall-clock and process-CPU seconds accumulated per name by wrapped callables."""

    def __init__(self) -> None:
        self.s: dict[str, float] = defaultdict(float)
        self.n: dict[str, int] = defaultdict(int)

    def wrap(self, obj, attr: str, name: str) -> None:
        """Replace ``obj.attr`` (instance attribute) by a timed call of the original."""
        orig = getattr(obj, attr)

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return orig(*args, **kwargs)
            finally:
                self.s[name] += time.perf_counter() - t0
                self.s[f"cpu_{name}"] += time.process_time() - c0
                self.n[name] += 1

        setattr(obj, attr, timed)

    def snapshot(self) -> dict[str, float]:
        return dict(self.s)


class Clock:
    """Wall-clock and process-CPU seconds of a block."""

    def __enter__(self) -> Clock:
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall, self.cpu = time.perf_counter() - self.t0, time.process_time() - self.c0


def diff(after: dict[str, float], before: dict[str, float]) -> dict[str, float]:
    return {k: v - before.get(k, 0.0) for k, v in after.items()}


def load_average() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


# ---------------------------------------------------------------------------- ours
def make_trainer(
    run_dir: str,
    n_cycles: int,
    device: str,
    threads: int | None,
    seed: int = 0,
    mode: str = "fp32",
    algo: str = "ddpg_her",
):
    from vds_torchrl.config import compose_config
    from vds_torchrl.trainers import Trainer

    overrides = [
        "env=fetch_push",
        f"algo={algo}",
        "curriculum=uniform",
        "logger=none",
        "trainer.progress_bar=false",
        f"trainer.n_cycles={n_cycles}",
        "trainer.n_test_rollouts=1",
        f"device={device}",
        f"seed={seed}",
        f"env.num_envs={NUM_ENVS}",
        f"algo.n_batches={UPDATES_PER_CYCLE}",
        *([f"algo.batch_size={BATCH}"] if algo == "ddpg_her" else []),
        f"trainer.precision={mode.split('+')[0]}",
        f"trainer.compile={'+compile' in mode}",
        f"trainer.overlap={'+overlap' in mode}",
    ]
    if threads:
        overrides.append(f"trainer.num_threads={threads}")
    # no callbacks: the loop's side jobs (checkpoints, progress bar) are not what is timed
    return Trainer(compose_config(overrides), run_dir, callbacks=[])


def instrument(trainer) -> Timers:
    timers = Timers()
    timers.wrap(trainer, "collect", "collect")
    timers.wrap(trainer, "store", "store")
    timers.wrap(trainer.replay, "_sample", "sample")  # what sample() and the loop's sample_batches() call
    timers.wrap(trainer.agent, "update", "update")
    timers.wrap(trainer, "evaluate", "evaluate")
    timers.wrap(trainer.agent.target_updater, "step", "target_and_curriculum")
    timers.wrap(trainer.curriculum, "train_cycle", "target_and_curriculum")
    base_env = getattr(trainer.train_env, "base_env", trainer.train_env)
    for sim in base_env.simulators:
        timers.wrap(sim, "step", "env_sim")
    return timers


def mode_round(trainer, n_cycles: int) -> float:
    """Env steps per second of one epoch of ``n_cycles`` cycles (cycles only, as ``env_steps_per_s``).

    ``trainer.overlap``: wall time of ``n_cycles`` cycles plus the wait for the episodes they started,
    so the round counts ``n_cycles`` collections and update phases, none stepped during an evaluation.
    """
    if trainer.cfg.trainer.overlap:
        from vds_torchrl.trainers.state import EpochProgress

        trainer.collector.wait()
        t0 = time.perf_counter()
        for _ in range(n_cycles):
            trainer.run_cycle(EpochProgress())
        trainer.collector.wait()
        return n_cycles * STEPS_PER_CYCLE / (time.perf_counter() - t0)
    trainer.n_cycles = n_cycles
    m = trainer.train(epochs=1)[-1]
    return n_cycles * STEPS_PER_CYCLE / (m["time/collect_s"] + m["time/update_s"] + m["time/curriculum_s"])


def trainer_round(trainer, timers: Timers, n_cycles: int) -> dict[str, float]:
    """One ``train_epoch`` of ``n_cycles`` cycles: rates and per-cycle ms breakdown.

    Wall-clock figures come from the trainer's ``time/*`` metrics and the wrapped
    methods; ``cpu_*`` figures are process CPU time (the epoch minus its evaluation),
    which a busy machine's time-slicing does not inflate when torch runs one thread.
    """
    trainer.n_cycles = n_cycles
    before = timers.snapshot()
    with Clock() as clock:
        m = trainer.train(epochs=1)[-1]
    d = diff(timers.snapshot(), before)
    cycles_s = m["time/collect_s"] + m["time/update_s"] + m["time/curriculum_s"]
    cycles_cpu = clock.cpu - d.get("cpu_evaluate", 0.0)
    per = 1e3 / n_cycles  # seconds over the round -> ms per cycle
    out = {
        "env_steps_per_s": n_cycles * STEPS_PER_CYCLE / cycles_s,
        "cpu_env_steps_per_s": n_cycles * STEPS_PER_CYCLE / cycles_cpu,
    }
    for prefix, total in (("", cycles_s), ("cpu_", cycles_cpu)):
        parts = {f"{prefix}{k}_ms": d.get(f"{prefix}{k}", 0.0) * per for k in PARTS[:-1]}
        parts[f"{prefix}other_ms"] = total * per - sum(parts.values())
        parts[f"{prefix}collect_env_sim_ms"] = d.get(f"{prefix}env_sim", 0.0) * per
        parts[f"{prefix}cycle_ms"] = total * per
        out.update(parts)
    out["eval_ms_per_rollout"] = m["time/eval_s"] * 1e3 / trainer.cfg.trainer.n_test_rollouts
    return out


# ---------------------------------------------------------------------------- roofline
def mlp(i: int, o: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for _ in range(LAYERS):
        layers += [nn.Linear(i, HIDDEN), nn.ReLU()]
        i = HIDDEN
    layers.append(nn.Linear(i, o))
    return nn.Sequential(*layers)


def optimizer_settings(opt: torch.optim.Optimizer) -> tuple[type[torch.optim.Optimizer], dict[str, object]]:
    """The class and constructor settings of a production optimizer (``fused``, ``lr``, betas, ...)."""
    return type(opt), dict(opt.defaults)


class PureDDPG:
    """The Baselines-HER DDPG update in plain torch (no tensordict, no torchrl).

    ``actor_optim`` / ``critic_optim``: (optimizer class, constructor kwargs), e.g. the
    production agent's from :func:`optimizer_settings`; default: torch's plain ``Adam(lr=1e-3)``.
    """

    def __init__(
        self,
        obs_dim: int,
        goal_dim: int,
        act_dim: int,
        max_u: float,
        gamma: float,
        device: str,
        actor_optim: tuple[type[torch.optim.Optimizer], dict[str, object]] | None = None,
        critic_optim: tuple[type[torch.optim.Optimizer], dict[str, object]] | None = None,
    ) -> None:
        d = obs_dim + goal_dim
        self.actor, self.critic = mlp(d, act_dim).to(device), mlp(d + act_dim, 1).to(device)
        self.actor_t, self.critic_t = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for p in (*self.actor_t.parameters(), *self.critic_t.parameters()):
            p.requires_grad_(False)
        plain = (torch.optim.Adam, {"lr": 1e-3})
        (cls_a, kw_a), (cls_c, kw_c) = actor_optim or plain, critic_optim or plain
        self.opt_a = cls_a(self.actor.parameters(), **kw_a)
        self.opt_c = cls_c(self.critic.parameters(), **kw_c)
        # detached views share storage, so they follow the in-place Adam steps
        self.critic_detached = {k: v.detach() for k, v in self.critic.named_parameters()}
        self.max_u, self.gamma, self.clip = max_u, gamma, (-1.0 / (1.0 - gamma), 0.0)
        g = torch.Generator().manual_seed(0)
        self.mean = torch.zeros(d, device=device)
        self.std = torch.ones(d, device=device)
        self.o = torch.randn(BATCH, obs_dim, generator=g).to(device)
        self.o2 = torch.randn(BATCH, obs_dim, generator=g).to(device)
        self.g = torch.randn(BATCH, goal_dim, generator=g).to(device)
        self.u = (torch.rand(BATCH, act_dim, generator=g) * 2 - 1).to(device) * max_u
        self.r = -(torch.rand(BATCH, 1, generator=g) < 0.9).float().to(device)

    def norm(self, o: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        x = torch.cat([o.clamp(-200, 200), g.clamp(-200, 200)], dim=-1)
        return ((x - self.mean) / self.std).clamp(-5, 5)

    def pi(self, net: nn.Module, x: torch.Tensor) -> torch.Tensor:
        return self.max_u * torch.tanh(net(x))

    def update(self) -> None:
        x, x2 = self.norm(self.o, self.g), self.norm(self.o2, self.g)
        with torch.no_grad():
            a2 = self.pi(self.actor_t, x2)
            q2 = self.critic_t(torch.cat([x2, a2 / self.max_u], dim=-1))
            y = (self.r + self.gamma * q2).clamp(*self.clip)
        q = self.critic(torch.cat([x, self.u / self.max_u], dim=-1))
        loss_c = (q - y).pow(2).mean()
        a = self.pi(self.actor, x)
        q_pi = torch.func.functional_call(self.critic, self.critic_detached, (torch.cat([x, a / self.max_u], dim=-1),))
        loss_a = -q_pi.mean() + (a / self.max_u).pow(2).mean()
        self.opt_c.zero_grad(set_to_none=True)
        self.opt_a.zero_grad(set_to_none=True)
        (loss_c + loss_a).backward()
        self.opt_c.step()
        self.opt_a.step()


def raw_env():
    import gymnasium as gym

    from vds_torchrl.envs.robotics import _register_robotics

    _register_robotics()
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    return env


def time_raw_env(env, rng: np.random.Generator, n: int, state: dict) -> tuple[float, float]:
    """Mean (wall, CPU) seconds of ``env.step`` (random actions); resets every T steps, not timed."""
    actions = rng.uniform(-1, 1, size=(n, env.action_space.shape[0]))
    wall = cpu = 0.0
    for i in range(n):
        if state["t"] == T:
            env.reset()
            state["t"] = 0
        with Clock() as c:
            env.step(actions[i])
        wall, cpu = wall + c.wall, cpu + c.cpu
        state["t"] += 1
    return wall / n, cpu / n


def time_pure_update(model: PureDDPG, n: int) -> tuple[float, float]:
    """Mean (wall, CPU) seconds of one pure-torch update (synchronised on CUDA, as our loop is by ``.item()``)."""
    sync = torch.cuda.synchronize if next(model.actor.parameters()).is_cuda else (lambda: None)
    sync()
    with Clock() as c:
        for _ in range(n):
            model.update()
        sync()
    return c.wall / n, c.cpu / n


# ---------------------------------------------------------------------------- SB3
def make_sb3(seed: int = 0):
    try:
        import gymnasium as gym
        from stable_baselines3 import DDPG, HerReplayBuffer
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        return None
    from vds_torchrl.envs.robotics import _register_robotics

    _register_robotics()
    env = gym.make(ENV_ID)
    n_act = env.action_space.shape[0]
    return DDPG(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        policy_kwargs=dict(net_arch=[HIDDEN] * LAYERS),
        batch_size=BATCH,
        train_freq=(STEPS_PER_CYCLE, "step"),
        gradient_steps=UPDATES_PER_CYCLE,
        learning_starts=STEPS_PER_CYCLE,
        buffer_size=1_000_000,
        action_noise=NormalActionNoise(np.zeros(n_act), 0.2 * np.ones(n_act)),
        device="cpu",
        verbose=0,
        seed=seed,
    )


def sb3_round(model, steps: int) -> tuple[float, float]:
    """(wall, CPU) env steps per second of ``steps`` more steps of ``model.learn``."""
    with Clock() as c:
        model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
    return steps / c.wall, steps / c.cpu


def roofline(t_env: float, t_update: float) -> float:
    return STEPS_PER_CYCLE / (STEPS_PER_CYCLE * t_env + UPDATES_PER_CYCLE * t_update)


def update_flops(obs_dim: int, goal_dim: int, act_dim: int, batch: int = BATCH) -> float:
    """Matrix-product FLOPs of one DDPG update (forward 2*B*sum(in*out) per net; backward 2x forward).

    Critic loss: Q(s, a) forward + backward (3 F_c), target actor and critic on s' (F_a + F_c);
    actor loss: pi(s) forward + backward (3 F_a), Q(s, pi(s)) forward + input gradients (2 F_c).
    Total 6 F_c + 4 F_a (elementwise ops, Adam and the normaliser are not counted).
    """

    def forward(n_in: int, n_out: int) -> float:
        sizes = [n_in] + [HIDDEN] * LAYERS + [n_out]
        return 2.0 * batch * sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))

    f_actor = forward(obs_dim + goal_dim, act_dim)
    f_critic = forward(obs_dim + goal_dim + act_dim, 1)
    return 6 * f_critic + 4 * f_actor


def flop_roofline(t_env: float, flops: float, rate: float) -> float:
    """``100 / (100 * t_env + 40 * update_flops / gemm_flops_per_s)``: env steps/s if updates ran at the GEMM rate."""
    return STEPS_PER_CYCLE / (STEPS_PER_CYCLE * t_env + UPDATES_PER_CYCLE * flops / rate)


# ---------------------------------------------------------------------------- profile
def profile_cycles(trainer, n_cycles: int, top: int = 15) -> list[dict[str, object]]:
    """Top functions by own time over ``n_cycles`` cycles (cProfile, so ms are inflated)."""
    trainer.n_cycles = n_cycles
    prof = cProfile.Profile()
    prof.enable()
    trainer.train(epochs=1)[-1]
    prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())
    rows = []
    for (file, line, fn), (_, ncalls, tottime, cumtime, _) in sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[
        :top
    ]:
        short = file.split("site-packages/")[-1].split("src/")[-1]
        rows.append(
            {
                "function": f"{short}:{line}({fn})",
                "calls_per_cycle": ncalls / n_cycles,
                "tottime_ms_per_cycle": 1e3 * tottime / n_cycles,
                "cumtime_ms_per_cycle": 1e3 * cumtime / n_cycles,
                "share_of_profiled": tottime / total,
            }
        )
    return rows


# ---------------------------------------------------------------------------- main
def main() -> None:
    parser = benchmark_parser("throughput", __doc__, "one round of one cycle per mode (about a minute)", threads=None)
    parser.add_argument("--device", default="cpu", help="device of our trainer and the pure-torch update (default cpu)")
    parser.add_argument("--no-sb3", action="store_true", help="skip stable-baselines3 even if installed")
    parser.add_argument("--no-profile", action="store_true", help="skip the cProfile pass")
    args = parser.parse_args()
    os.environ.setdefault("RL_WARNINGS", "0")
    set_threads(args.threads)

    # --quick: one round of one cycle per mode, so the whole run stays near a minute with 7 trainers
    rounds, cycles = (1, 1) if args.quick else (6, 4)
    warm_cycles = 1 if args.quick else 2  # each mode's and backbone's warm-up epoch
    load_start = load_average()
    if load_start is not None and torch.get_num_threads() > 1 and load_start > 0.5:
        print(
            f"note: load average {load_start:.1f} with {torch.get_num_threads()} torch threads on {os.cpu_count()} CPUs:"
            " multi-threaded torch slows down several-fold when it shares the cores; --threads 1 gives steadier figures",
            flush=True,
        )
    t_start = time.perf_counter()

    run_dir = tempfile.mkdtemp(prefix="vds_throughput_")
    trainer = make_trainer(run_dir, n_cycles=2 if args.quick else 3, device=args.device, threads=args.threads)
    trainer.train(epochs=1)[-1]  # warm-up: fills the buffer past one batch, first updates
    # the other modes: the same loop with trainer.precision=<p> (and trainer.compile=true), timed in the same rounds
    # bf16 modes only where bf16 is fast: elsewhere torch emulates it, 10-20x slower (the issue: modes "supported on
    # the machine"); they are listed under modes_skipped
    from vds_torchrl.modules.precision import bf16_is_fast

    skipped = (
        {}
        if bf16_is_fast(torch.device(args.device))
        else {
            name: f"no AMX/AVX512-BF16 ({torch.backends.cpu.get_cpu_capability()}): bf16 is emulated"
            for name in MODES
            if name.startswith("bf16")
        }
    )
    modes = {
        name: make_trainer(
            tempfile.mkdtemp(prefix=f"vds_throughput_{name}_"), warm_cycles, args.device, args.threads, 0, name
        )
        for name in MODES
        if name != "fp32" and name not in skipped
    }
    backbones = {
        name: make_trainer(
            tempfile.mkdtemp(prefix=f"vds_throughput_{name}_"), warm_cycles, args.device, args.threads, algo=name
        )
        for name in ALGOS
    }
    for other in (*modes.values(), *backbones.values()):
        other.train(epochs=1)
    timers = instrument(trainer)
    if not args.quick:  # --quick: its one round is rough anyway
        trainer_round(trainer, timers, 1)  # warm the wrappers

    env = raw_env()
    env_state, rng = {"t": 0}, np.random.default_rng(0)
    time_raw_env(env, rng, 50, env_state)
    dims = (
        env.observation_space["observation"].shape[0],
        env.observation_space["desired_goal"].shape[0],
        env.action_space.shape[0],
        float(env.action_space.high[0]),
        1.0 - 1.0 / T,
        args.device,
    )
    # the roofline's update with production's optimizer settings (fused Adam), and with default Adam
    prod_optim = {
        "actor": optimizer_settings(trainer.agent.actor_optim),
        "critic": optimizer_settings(trainer.agent.critic_optim),
    }
    pures = {
        "": PureDDPG(*dims, actor_optim=prod_optim["actor"], critic_optim=prod_optim["critic"]),
        "_default_adam": PureDDPG(*dims),
    }
    for pure in pures.values():
        time_pure_update(pure, 10)

    sb3 = None if args.no_sb3 else make_sb3()
    if sb3 is not None:
        sb3.learn(total_timesteps=2 * STEPS_PER_CYCLE, progress_bar=False)  # warm-up past learning_starts

    per_round: dict[str, list] = defaultdict(list)
    for r in range(rounds):
        for k, v in trainer_round(trainer, timers, cycles).items():
            per_round[k].append(v)
        for name, other in (*modes.items(), *backbones.items()):
            per_round[f"{name}_env_steps_per_s"].append(mode_round(other, cycles))
        t_env = time_raw_env(env, rng, 200, env_state)
        order = list(pures) if r % 2 == 0 else list(pures)[::-1]  # alternate which optimizer goes first
        t_upd = {opt: time_pure_update(pures[opt], UPDATES_PER_CYCLE) for opt in order}
        for prefix, i in (("", 0), ("cpu_", 1)):
            per_round[f"{prefix}t_env_ms"].append(1e3 * t_env[i])
            for opt in pures:
                per_round[f"{prefix}t_update{opt}_ms"].append(1e3 * t_upd[opt][i])
                per_round[f"{prefix}roofline{opt}_env_steps_per_s"].append(roofline(t_env[i], t_upd[opt][i]))
        line = (
            f"round {r + 1}/{rounds} (wall | cpu): ours {per_round['env_steps_per_s'][-1]:6.1f} | "
            f"{per_round['cpu_env_steps_per_s'][-1]:6.1f}   roofline {per_round['roofline_env_steps_per_s'][-1]:6.1f} | "
            f"{per_round['cpu_roofline_env_steps_per_s'][-1]:6.1f} (default Adam "
            f"{per_round['roofline_default_adam_env_steps_per_s'][-1]:6.1f})"
        )
        if sb3 is not None:
            wall, cpu = sb3_round(sb3, cycles * STEPS_PER_CYCLE)
            per_round["sb3_env_steps_per_s"].append(wall)
            per_round["cpu_sb3_env_steps_per_s"].append(cpu)
            line += f"   sb3 {wall:6.1f} | {cpu:6.1f}"
        print(line + "  steps/s", flush=True)

    med = {k: statistics.median(v) for k, v in per_round.items()}

    def paired(num: str, den: str) -> list[float]:
        return [a / b for a, b in zip(per_round[num], per_round[den])]

    def summary(prefix: str) -> dict[str, object]:
        """Headline figures and the per-cycle breakdown, wall-clock (``""``) or CPU time (``"cpu_"``)."""
        p = prefix
        ours = med[f"{p}env_steps_per_s"]
        roof = roofline(med[f"{p}t_env_ms"] / 1e3, med[f"{p}t_update_ms"] / 1e3)
        roof_default = roofline(med[f"{p}t_env_ms"] / 1e3, med[f"{p}t_update_default_adam_ms"] / 1e3)
        out: dict[str, object] = {
            "env_steps_per_s": ours,
            # the roofline with production's optimizer settings (fused Adam)
            "roofline_env_steps_per_s": roof,
            # ratios: median over rounds of the ratio within each round (paired, so a load
            # change during one round moves both sides); rates: medians over rounds
            "ratio_vs_roofline": statistics.median(paired(f"{p}env_steps_per_s", f"{p}roofline_env_steps_per_s")),
            # for comparison: the same roofline with torch's default (unfused) Adam
            "roofline_default_adam_env_steps_per_s": roof_default,
            "ratio_vs_roofline_default_adam": statistics.median(
                paired(f"{p}env_steps_per_s", f"{p}roofline_default_adam_env_steps_per_s")
            ),
        }
        if sb3 is not None:
            out["sb3_env_steps_per_s"] = med[f"{p}sb3_env_steps_per_s"]
            out["ratio_vs_sb3"] = statistics.median(paired(f"{p}env_steps_per_s", f"{p}sb3_env_steps_per_s"))
            # the most any implementation of this schedule at the roofline could reach
            out["roofline_over_sb3"] = statistics.median(
                paired(f"{p}roofline_env_steps_per_s", f"{p}sb3_env_steps_per_s")
            )
        # best round (least disturbed by other load): max rate over rounds
        best = {
            "env_steps_per_s": max(per_round[f"{p}env_steps_per_s"]),
            "roofline_env_steps_per_s": max(per_round[f"{p}roofline_env_steps_per_s"]),
        }
        best["ratio_vs_roofline"] = best["env_steps_per_s"] / best["roofline_env_steps_per_s"]
        best["roofline_default_adam_env_steps_per_s"] = max(per_round[f"{p}roofline_default_adam_env_steps_per_s"])
        if sb3 is not None:
            best["sb3_env_steps_per_s"] = max(per_round[f"{p}sb3_env_steps_per_s"])
            best["ratio_vs_sb3"] = best["env_steps_per_s"] / best["sb3_env_steps_per_s"]
        out["best_of_rounds"] = best
        cycle = med[f"{p}cycle_ms"]
        b: dict[str, object] = {f"{k}_ms": med[f"{p}{k}_ms"] for k in PARTS}
        b["cycle_ms"] = cycle
        b["share"] = {k: med[f"{p}{k}_ms"] / cycle for k in PARTS}
        b["collect_env_sim_ms"] = med[f"{p}collect_env_sim_ms"]
        b["collect_policy_and_plumbing_ms"] = med[f"{p}collect_ms"] - med[f"{p}collect_env_sim_ms"]
        b["ours_update_ms_each"] = med[f"{p}update_ms"] / UPDATES_PER_CYCLE
        b["ours_sample_ms_each"] = med[f"{p}sample_ms"] / UPDATES_PER_CYCLE
        b["pure_update_ms_each"] = med[f"{p}t_update_ms"]
        b["pure_update_default_adam_ms_each"] = med[f"{p}t_update_default_adam_ms"]
        b["raw_env_step_ms"] = med[f"{p}t_env_ms"]
        b["roofline_cycle_ms"] = STEPS_PER_CYCLE * med[f"{p}t_env_ms"] + UPDATES_PER_CYCLE * med[f"{p}t_update_ms"]
        b["excess_over_roofline_ms"] = {
            # policy, exploration and env.rollout plumbing around the simulator
            "collect_policy_plumbing": b["collect_policy_and_plumbing_ms"],
            # simulator time inside our env minus 100 x the raw step
            "collect_simulator": med[f"{p}collect_env_sim_ms"] - STEPS_PER_CYCLE * med[f"{p}t_env_ms"],
            "store": med[f"{p}store_ms"],  # extend + normaliser update on HER samples
            "sample": med[f"{p}sample_ms"],  # 40 HER batches
            "update": med[f"{p}update_ms"] - UPDATES_PER_CYCLE * med[f"{p}t_update_ms"],  # 40 x (ours - pure torch)
            "target_and_curriculum": med[f"{p}target_and_curriculum_ms"],
            "other": med[f"{p}other_ms"],  # loop, success .item()
        }
        out["breakdown"] = b
        return out

    wall, cpu = summary(""), summary("cpu_")
    eval_ms = med["eval_ms_per_rollout"]
    # a Baselines epoch: 50 cycles + 10 test rollouts per env
    epoch_rate = 50 * STEPS_PER_CYCLE / (50 * med["cycle_ms"] / 1e3 + 10 * eval_ms / 1e3)

    result: dict[str, object] = {"env_id": ENV_ID, "quick": args.quick, "clock": "wall"}
    # FLOP roofline per precision: the update's matrix FLOPs at the large-GEMM rate measured here
    flops = update_flops(*dims[:3])
    gemm = gemm_rates(args.device, reps=3 if args.quick else 10)
    t_env_med = med["t_env_ms"] / 1e3
    result["update_gflop"] = flops / 1e9
    result["gemm_gflops_per_s"] = {k: v / 1e9 for k, v in gemm.items()}
    result["flop_roofline_env_steps_per_s"] = flop_roofline(t_env_med, flops, gemm["fp32"])
    result["ratio_vs_flop_roofline"] = med["env_steps_per_s"] / result["flop_roofline_env_steps_per_s"]
    result["flop_roofline_bf16_env_steps_per_s"] = flop_roofline(t_env_med, flops, gemm["bf16"])
    # one entry per mode (the same loop, trainer.precision/compile), medians over the same rounds
    result["modes"] = {"fp32": med["env_steps_per_s"], **{n: med[f"{n}_env_steps_per_s"] for n in modes}}
    result["mode"] = max(result["modes"], key=result["modes"].get)  # the fastest (learning parity: see README)
    result["modes_skipped"] = skipped
    # the fastest mode against the FLOP roofline of its precision (with overlap the serial roofline is no bound)
    fastest_precision = "bf16" if result["mode"].startswith("bf16") else "fp32"
    result["ratio_mode_vs_flop_roofline"] = result["modes"][result["mode"]] / flop_roofline(
        t_env_med, flops, gemm[fastest_precision]
    )
    result["target_ratio_mode_vs_flop_roofline"] = TARGET_MODE_VS_FLOP_ROOFLINE
    mode_key = "env_steps_per_s" if result["mode"] == "fp32" else f"{result['mode']}_env_steps_per_s"
    result["ratio_mode_vs_sb3"] = (
        statistics.median(paired(mode_key, "sb3_env_steps_per_s")) if sb3 is not None else None
    )
    result["target_ratio_mode_vs_sb3"] = TARGET_MODE_VS_SB3
    for name in backbones:  # sac_her_env_steps_per_s, td3_her_env_steps_per_s beside DDPG's env_steps_per_s
        result[f"{name}_env_steps_per_s"] = med[f"{name}_env_steps_per_s"]
        result[f"ratio_{name}_vs_ddpg"] = statistics.median(paired(f"{name}_env_steps_per_s", "env_steps_per_s"))
    result["ratio_bf16_vs_flop_roofline_bf16"] = (
        result["modes"]["bf16"] / result["flop_roofline_bf16_env_steps_per_s"] if "bf16" in result["modes"] else None
    )
    for name in modes:
        result[f"ratio_{name}_vs_fp32"] = statistics.median(paired(f"{name}_env_steps_per_s", "env_steps_per_s"))
    result.update({k: v for k, v in wall.items() if k != "breakdown"})
    result.setdefault("sb3_env_steps_per_s", None)  # the keys stay when SB3 is not installed
    result.setdefault("ratio_vs_sb3", None)
    result["measured"] = "Trainer.train(epochs=1), the production loop of vds-train (no callbacks)"
    # the settings the roofline's optimizers were built with: production's (fused Adam)
    result["roofline_optimizer"] = {name: {"class": cls.__name__, **kw} for name, (cls, kw) in prod_optim.items()}
    result["roofline_default_adam_optimizer"] = {"class": "Adam", "lr": 1e-3}
    result["target_ratio_vs_roofline"] = TARGET_VS_ROOFLINE
    if sb3 is not None:
        import stable_baselines3

        result["target_ratio_vs_sb3"] = TARGET_VS_SB3
        result["sb3_version"] = stable_baselines3.__version__
    result["breakdown"] = wall["breakdown"]
    result["cpu_time"] = cpu
    result.update(
        {
            "epoch_env_steps_per_s_with_eval": epoch_rate,
            "threads_flag": args.threads,
            "device": args.device,
            "rounds": rounds,
            "cycles_per_round": cycles,
            "per_round": {
                k: per_round[k]
                for k in (
                    "env_steps_per_s",
                    "roofline_env_steps_per_s",
                    "roofline_default_adam_env_steps_per_s",
                    "sb3_env_steps_per_s",
                    "cpu_env_steps_per_s",
                    "cpu_roofline_env_steps_per_s",
                    "cpu_roofline_default_adam_env_steps_per_s",
                    "cpu_sb3_env_steps_per_s",
                )
                if k in per_round
            }
            | {f"{n}_env_steps_per_s": per_round[f"{n}_env_steps_per_s"] for n in (*modes, *backbones)},
            **machine_info(),
            "load_average_start": load_start,
            "load_average_end": load_average(),
        }
    )
    if not args.no_profile:
        result["profile_top"] = profile_cycles(trainer, 1 if args.quick else cycles)
    result["wall_s"] = time.perf_counter() - t_start

    for name, s in (("wall clock", wall), ("process CPU time", cpu)):
        b = s["breakdown"]
        print(f"\n[{name}]")
        print(f"ours      {s['env_steps_per_s']:8.1f} env-steps/s  (training cycles only)")
        print(
            f"roofline  {s['roofline_env_steps_per_s']:8.1f} env-steps/s  (t_env {b['raw_env_step_ms']:.2f} ms, "
            f"t_update {b['pure_update_ms_each']:.2f} ms, fused Adam) -> ours/roofline {s['ratio_vs_roofline']:.2f} (target >= {TARGET_VS_ROOFLINE})"
        )
        print(
            f"  default Adam {s['roofline_default_adam_env_steps_per_s']:8.1f} env-steps/s  "
            f"(t_update {b['pure_update_default_adam_ms_each']:.2f} ms) -> ours/roofline {s['ratio_vs_roofline_default_adam']:.2f}"
        )
        if sb3 is not None:
            print(
                f"sb3       {s['sb3_env_steps_per_s']:8.1f} env-steps/s  -> ours/sb3 {s['ratio_vs_sb3']:.2f} (target >= {TARGET_VS_SB3};"
                f" roofline/sb3 {s['roofline_over_sb3']:.2f} bounds it)"
            )
        else:
            print("sb3       not run (stable-baselines3 not importable, or --no-sb3)")
        bb = s["best_of_rounds"]
        print(
            f"best round: ours {bb['env_steps_per_s']:.1f}, roofline {bb['roofline_env_steps_per_s']:.1f}"
            + (f", sb3 {bb['sb3_env_steps_per_s']:.1f}" if sb3 is not None else "")
            + f" -> ours/roofline {bb['ratio_vs_roofline']:.2f}"
            + (f", ours/sb3 {bb['ratio_vs_sb3']:.2f}" if sb3 is not None else "")
        )
        print(f"per cycle of 100 env steps: {b['cycle_ms']:.0f} ms (roofline {b['roofline_cycle_ms']:.0f} ms)")
        for k in PARTS:
            print(f"  {k:24s} {b[f'{k}_ms']:8.1f} ms  ({b['share'][k]:5.1%})")
        print(
            f"  collect = simulator {b['collect_env_sim_ms']:.1f} ms + policy/plumbing {b['collect_policy_and_plumbing_ms']:.1f} ms;"
            f" update each: ours {b['ours_update_ms_each']:.2f} ms vs pure torch {b['pure_update_ms_each']:.2f} ms;"
            f" sample each {b['ours_sample_ms_each']:.2f} ms"
        )
        print("  ms over the roofline: " + ", ".join(f"{k} {v:+.0f}" for k, v in b["excess_over_roofline_ms"].items()))
    print(
        f"FLOP roofline: update {result['update_gflop']:.2f} GFLOP; GEMM fp32 {result['gemm_gflops_per_s']['fp32']:.0f},"
        f" bf16 {result['gemm_gflops_per_s']['bf16']:.0f} GFLOP/s -> fp32 {result['flop_roofline_env_steps_per_s']:.0f},"
        f" bf16 {result['flop_roofline_bf16_env_steps_per_s']:.0f} env-steps/s; ours/fp32 FLOP roofline"
        f" {result['ratio_vs_flop_roofline']:.2f}"
    )
    print(
        "modes (trainer.precision[+compile]): "
        + ", ".join(f"{n} {v:.1f}" for n, v in result["modes"].items())
        + "".join(f"; {n}/fp32 {result[f'ratio_{n}_vs_fp32']:.2f}x" for n in modes)
        + f"; fastest: {result['mode']}"
    )
    print(
        f"fastest mode ({result['mode']}): ours/FLOP roofline of its precision {result['ratio_mode_vs_flop_roofline']:.2f}"
        f" (target >= {TARGET_MODE_VS_FLOP_ROOFLINE})"
        + (
            f", ours/sb3 {result['ratio_mode_vs_sb3']:.2f} (target >= {TARGET_MODE_VS_SB3})"
            if result["ratio_mode_vs_sb3"] is not None
            else ", ours/sb3 not measured (no SB3)"
        )
    )
    print(
        "backbones (fp32, own presets): "
        + ", ".join(
            f"{n} {result[f'{n}_env_steps_per_s']:.1f} ({result[f'ratio_{n}_vs_ddpg']:.2f}x DDPG)" for n in backbones
        )
    )
    print(f"\nBaselines epoch incl. 10 eval rollouts per env (wall): {epoch_rate:.1f} env-steps/s")
    if "profile_top" in result:
        print("top functions by own time (cProfile, inflated by the profiler):")
        for row in result["profile_top"][:10]:
            print(f"  {row['tottime_ms_per_cycle']:7.1f} ms/cycle  {row['function']}")
    busy = load_start is not None and load_start > (os.cpu_count() or 1) - torch.get_num_threads() + 0.5
    print(
        f"torch threads {torch.get_num_threads()}, load average {load_start} -> {result['load_average_end']}"
        + ("  (machine busy: trust the CPU-time figures, and --threads 1)" if busy else "")
    )
    write_result(result, results_path("throughput", args.quick, args.out), args.quick)


if __name__ == "__main__":
    main()
