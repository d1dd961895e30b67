"""``trainer.overlap=true``: the next cycle's episodes are stepped in a collector process while this cycle learns.

Baselines alternates strictly: collect with the policy of the end of the previous cycle, then
update. Here a second process holds its own copy of the training simulators and of the
exploring policy, and the main process, right after it has received cycle ``c``'s episodes and
shown them to the curriculum, starts cycle ``c + 1``'s: it resets the envs (in the worker),
lets the curriculum choose their goals (in the main process, with the curriculum's current
state: VDS's ensemble, a teacher's GMM), and sends those initial states with the current
policy weights. The worker steps the episodes while the main process stores cycle ``c``, runs
its updates and the curriculum's learning step. The one deviation from Baselines: **the
episodes of cycle ``c + 1`` are collected with the policy (and goals chosen by the curriculum)
of the end of cycle ``c - 1``, one cycle older** (policy lag 1).

What holds: every random number of the stepping (the envs' streams, exploration noise) is
drawn in the worker and every other one in the main process, at fixed points of the cycle, so
a run is as deterministic as without overlap, and a checkpoint holds the worker's streams and
the episodes in flight, so resume continues the run exactly. The numbers differ from a run
without overlap (the policy lag). Only the main process learns; the worker only acts.

Why a process and not a thread (or torchrl's ``MultiSyncCollector``): stepping and the policy
are Python-bound, and a collector thread measured no gain at all on FetchPush (GIL);
torchrl's collectors reset their envs inside the worker, where the curriculum cannot choose
the goals from the main process's state, so this worker takes the initial states from it.
"""

from __future__ import annotations

import atexit
import multiprocessing
import signal
import traceback
import weakref

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

#: seeds the worker's torch stream (exploration noise) apart from the main process's
WORKER_SEED_OFFSET = 7_777_777


_DIED = "the collector process of trainer.overlap=true died; rerun with trainer.overlap=false to see why"


#: seconds the worker may take to build its envs and policy before the trainer gives up
START_TIMEOUT_S = 300


class CollectorProcessError(RuntimeError):
    """The collector process failed or died; the message says what it reported."""


def _close_at_exit(ref: weakref.ref) -> None:
    """Runs before multiprocessing's own exit handler, which would wait forever on a worker that ignores SIGTERM."""
    process = ref()
    if process is not None:
        process.close(timeout=2)


def _build_worker(cfg, keys: GoalKeys):
    """The worker's training envs (seeded as the main process's) and exploring policy, on the CPU."""
    from vds_torchrl.algorithms import ALGORITHMS
    from vds_torchrl.envs.factory import make_env
    from vds_torchrl.trainers.builders import discount, make_exploring_policy

    torch.set_num_threads(1)  # the main process has the other core(s)
    env = make_env(
        cfg.env.id,
        num_envs=cfg.env.num_envs,
        seed=cfg.seed,
        max_episode_steps=cfg.env.max_episode_steps,
        device="cpu",
        keys=keys,
    )
    agent_class = ALGORITHMS[cfg.algo.name].agent_class()
    agent = agent_class.from_config(cfg.algo, env, discount(cfg, env.max_episode_steps), torch.device("cpu"), keys)
    policy, random_phase = make_exploring_policy(cfg, agent, env, keys)
    torch.manual_seed(int(cfg.seed) + WORKER_SEED_OFFSET)
    return env, agent.explore_policy, policy, random_phase


def _worker_main(conn, parent_end, cfg, keys: GoalKeys) -> None:
    """Serve the main process's requests until it sends ``close`` or goes away."""
    parent_end.close()  # a forked worker holds both ends: without this it would never see the main process exit
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the trainer answers signals: it needs this worker to finish
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        env, explore, policy, random_phase = _build_worker(cfg, keys)
        conn.send(("ok", None))
    except Exception as err:  # noqa: BLE001 - reported to the main process, which raises it
        conn.send(("error", f"{type(err).__name__}: {err}"))
        return
    while True:
        try:
            command, args = conn.recv()
        except (EOFError, OSError):  # the main process is gone
            break
        if command == "close":
            break
        try:
            if command == "reset":
                out = env.reset()
            elif command == "candidates":
                out = env.sample_goal_candidates(*args)
            elif command == "rollout":
                initial, weights, random_active = args
                explore.load_state_dict(weights)
                if random_phase is not None:
                    random_phase.active = random_active
                with torch.no_grad():
                    out = env.rollout(
                        env.max_episode_steps,
                        policy,
                        auto_reset=False,
                        tensordict=initial,
                        break_when_any_done=False,
                    )
            elif command == "get_rng":  # the envs' streams: the same layout as without overlap
                out = env.rng_state()
            elif command == "set_rng":
                env.set_rng_state(args[0])
                out = None
            elif command == "get_torch_rng":  # the exploration noise's stream
                out = torch.get_rng_state()
            elif command == "set_torch_rng":
                torch.set_rng_state(args[0])
                out = None
            else:
                raise ValueError(f"unknown request {command!r}")
            conn.send(("ok", out))
        except Exception as err:  # noqa: BLE001
            conn.send(("error", f"{type(err).__name__}: {err} ({traceback.format_exc(limit=-1).strip()})"))
    env.close(raise_if_closed=False)


class CollectorProcess:
    """The worker process and its pipe: one request at a time, answered in order."""

    def __init__(self, cfg, keys: GoalKeys = DEFAULT_KEYS, device: torch.device | None = None) -> None:
        # fork: 0.3 s to start against 7.5 s for spawn (a fresh interpreter importing torch), and the
        # worker only runs CPU code; spawn where the main process uses CUDA (a forked child cannot)
        forkable = "fork" in multiprocessing.get_all_start_methods() and getattr(device, "type", "cpu") == "cpu"
        context = multiprocessing.get_context("fork" if forkable else "spawn")
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_worker_main, args=(child, self._conn, cfg, keys), daemon=True)
        self._process.start()
        child.close()
        self._in_flight = 0
        self.before_call = None  # set by the collector: receives the episodes in flight before another request
        atexit.register(_close_at_exit, weakref.ref(self))  # an unclosed trainer must not hang the interpreter's exit
        if not self._conn.poll(START_TIMEOUT_S):
            self.close(timeout=2)
            raise CollectorProcessError(f"the collector process did not start within {START_TIMEOUT_S} s")
        self._answer()  # the worker built its envs and policy

    def request(self, command: str, *args) -> None:
        try:
            self._conn.send((command, args))
        except OSError:  # a broken pipe: the worker is gone
            raise CollectorProcessError(_DIED) from None
        self._in_flight += 1

    def _answer(self):
        try:
            status, out = self._conn.recv()
        except (EOFError, OSError):
            raise CollectorProcessError(_DIED) from None
        if status != "ok":
            raise CollectorProcessError(f"collector process (trainer.overlap=true): {out}")
        return out

    def answer(self):
        """The answer to the oldest request not yet answered."""
        self._in_flight -= 1
        return self._answer()

    def call(self, command: str, *args):
        """A request answered at once (after the episodes in flight, e.g. for figures or a checkpoint)."""
        if self._in_flight and self.before_call is not None:
            self.before_call()
        if self._in_flight:
            raise CollectorProcessError(f"request {command!r} while a rollout is in flight")
        self.request(command, *args)
        return self.answer()

    def close(self, timeout: float = 10) -> None:
        """Stop the worker (idempotent): it finishes what it is doing, then exits; killed after ``timeout`` s."""
        if self._conn.closed:
            return
        if self._process.is_alive():
            try:
                while self._in_flight and self._conn.poll(timeout):  # the worker finishes its request first
                    self.answer()
                self._conn.send(("close", ()))
            except (CollectorProcessError, OSError):
                pass
            self._process.join(timeout=timeout)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(timeout=timeout)
        self._conn.close()


class RemoteGoalEnv(EnvBase):
    """The main process's view of the worker's training envs: the curriculum's transform wraps it.

    Reset, ``sample_goal_candidates`` and the random streams go to the worker; what does not change
    (specs and :attr:`STATIC_ATTRIBUTES`: ``family``, ``goal_space``, ``max_episode_steps``...) comes
    from ``local``, a copy of the envs built from the same config that never steps; any other
    attribute (a position, the simulators) is refused, since ``local``'s would be stale. Steps
    happen only in the worker.
    """

    def __init__(self, local: EnvBase, process: CollectorProcess) -> None:
        super().__init__(device=local.device, batch_size=local.batch_size)
        self.__dict__["local"] = local  # not a submodule
        self.process = process
        self.observation_spec = local.observation_spec.clone()
        self.action_spec = local.action_spec.clone()
        self.reward_spec = local.reward_spec.clone()
        self.done_spec = local.done_spec.clone()
        if local.state_spec is not None and len(local.state_spec.keys()):
            self.state_spec = local.state_spec.clone()

    #: what ``local`` answers for the worker's envs: fixed at construction (a position, a simulator's state would not be)
    STATIC_ATTRIBUTES = frozenset(
        {
            "family", "goal_space", "max_episode_steps", "num_envs", "keys", "env_id", "maze_name", "layout",
            "start", "wall_layout", "start_position", "observation_dim", "goal_dim", "action_dim", "max_action",
        }
    )  # fmt: skip

    def __getattr__(self, name: str):
        try:
            return super().__getattr__(name)
        except AttributeError:
            if name not in self.STATIC_ATTRIBUTES or "local" not in self.__dict__:
                if name.startswith("_"):
                    raise
                raise AttributeError(
                    f"{type(self).__name__} has no {name!r}: with trainer.overlap=true the training envs step in "
                    f"the collector process (static attributes only: {', '.join(sorted(self.STATIC_ATTRIBUTES))})"
                ) from None
            return getattr(self.__dict__["local"], name)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "_reset" in tensordict.keys() and not bool(tensordict.get("_reset").all()):
            raise CollectorProcessError("trainer.overlap=true resets every env at once (no partial resets)")
        return self.process.call("reset").to(self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise CollectorProcessError("with trainer.overlap=true the training envs step in the collector process")

    def _set_seed(self, seed: int | None) -> None:
        pass  # the worker's envs are seeded from the config when they are built

    def sample_goal_candidates(self, n: int) -> torch.Tensor:
        return self.process.call("candidates", n).to(self.device)

    def rng_state(self) -> dict:
        return self.process.call("get_rng")

    def set_rng_state(self, state: dict) -> None:
        self.process.call("set_rng", state)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.local.close(raise_if_closed=False)
        super().close(raise_if_closed=False)


class OverlappedCollector:
    """Episodes from the collector process, one cycle ahead (the :class:`EpisodeCollector` of overlap mode).

    :meth:`collect` returns the episodes started by the last :meth:`start_next` (starting them
    first when none are in flight, as at the first cycle); :meth:`start_next` resets the envs
    through ``env`` (the curriculum-wrapped :class:`RemoteGoalEnv`) and sends the policy's weights.
    """

    def __init__(self, env: EnvBase, process: CollectorProcess, explore_policy, episode_length: int) -> None:
        self.env, self.process, self.explore_policy = env, process, explore_policy
        self.episode_length = int(episode_length)
        self._ready: TensorDictBase | None = None  # received, not yet returned (checkpoints hold it)
        self._in_flight = False
        ref = weakref.ref(self)  # no reference cycle: an unclosed trainer is collected and its worker closed
        process.before_call = lambda: ref() is not None and ref().wait()

    def start_next(self, random_active: bool = False) -> None:
        """Choose the next episodes' goals now and have the worker step them with the current weights."""
        if self._in_flight or self._ready is not None:
            return
        with torch.no_grad():
            initial = self.env.reset().cpu()
        weights = {k: v.detach().cpu().clone() for k, v in self.explore_policy.state_dict().items()}
        self.process.request("rollout", initial, weights, bool(random_active))
        self._in_flight = True

    def _receive(self) -> TensorDictBase:
        if self._ready is None:
            try:
                self._ready = self.process.answer().to(self.env.device)
            finally:  # also after a worker error: nothing is in flight any more
                self._in_flight = False
        return self._ready

    def wait(self) -> None:
        """Wait for the episodes in flight (if any); :meth:`collect` returns them next."""
        if self._in_flight:
            self._receive()

    def collect(self, random_active: bool = False) -> TensorDictBase:
        """The next cycle's ``[num_envs, T]`` episodes (waits for the worker if it is still stepping)."""
        self.start_next(random_active)
        rollout, self._ready = self._receive(), None
        return rollout

    def state_dict(self) -> dict:
        """The episodes in flight (waited for) and the worker's noise stream, so a resumed run continues exactly.

        The worker's env streams are the checkpoint's ``rng.train_env``, in the layout of a run
        without overlap: a checkpoint of either mode loads in the other (then without the episodes
        in flight, which a run without overlap does not have).
        """
        self.wait()
        return {
            "pending_rollout": None if self._ready is None else self._ready.cpu().to_dict(),
            "worker_torch_rng": self.process.call("get_torch_rng"),
        }

    def load_state_dict(self, state: dict) -> None:
        if "worker_torch_rng" in state:
            self.process.call("set_torch_rng", state["worker_torch_rng"])
        pending = state.get("pending_rollout")
        if pending is not None:
            batch = next(iter(_leaves(pending))).shape[:2]
            self._ready = TensorDict(pending, batch_size=batch).to(self.env.device)

    def shutdown(self) -> None:
        self.process.close()


def _leaves(tree: dict):
    for value in tree.values():
        if isinstance(value, dict):
            yield from _leaves(value)
        else:
            yield value
