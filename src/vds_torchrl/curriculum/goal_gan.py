"""GoalGAN (Florensa et al. 2018): an LSGAN that generates goals of intermediate difficulty.

A generator maps noise to goals of the unit box; a discriminator learns to score the goals
of intermediate difficulty (GOID: mean success over the goal's tries in ``[goid_low,
goid_high]``) high and every other tried goal, and the generator's own goals, low; the
generator learns to be scored as a GOID. Losses of the paper (LSGAN with ``a, b, c = -1, 1, 0``)::

    D: mean (D(x) - (2 y - 1))^2 over labelled goals x (y = 1 for GOIDs)  +  mean (D(G(z)) + 1)^2
    G: mean D(G(z))^2

The schedule follows TeachMyAgent (``teachers/algos/goal_gan.py``, from rllab-curriculum):

* every new goal is proposed ``rollouts_per_goal`` times: the first time when it is drawn,
  the others from a queue that later proposals take first;
* a new goal is, with probability ``p_old``, an earlier GOID replayed with Gaussian noise
  ``goal_noise`` (when there is one), otherwise a generated goal with the same noise, both
  clipped to the box; before the GAN's first training the generated goals are uniform;
* episodes are grouped by their goal: once a goal has ``rollouts_per_goal`` successes, it is
  labelled; after ``update_size`` labelled goals the GAN trains ``iterations`` steps on them
  (skipped, as there, when none is a GOID) and they are dropped.

Grouping is by the goal's value as the episodes report it (after the goal space's
projection, e.g. out of maze walls, which is deterministic, so all tries of a goal agree):
the teacher needs no episode ids and the labelled goal is the one actually tried.

Deliberate differences from TeachMyAgent: the generator's target is the paper's ``c = 0``
(rllab's code uses 1), replayed goals are earlier GOIDs as in the paper (TeachMyAgent keeps
mastered goals, mean success above ``goid_high``) and are labelled like generated ones (as in
the paper's Algorithm 1), that buffer keeps the latest :data:`OLD_GOALS_CAPACITY` goals
(TeachMyAgent thins it by distance instead), both networks have ``hidden`` units and use
Adam, and the generator's sigmoid output spans exactly the box.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from vds_torchrl.curriculum.teacher import BoxTeacher, BoxTeacherCurriculum
from vds_torchrl.keys import DEFAULT_KEYS, GoalKeys

__all__ = ["GoalGANTeacher", "make_goal_gan_curriculum"]

GOAL_GAN_SALT = 1_004  # the teacher's random stream, apart from every other curriculum's
BATCH_SIZE = 64  # labelled and generated goals per GAN step (rllab-curriculum's batch_size)
OLD_GOALS_CAPACITY = 10_000  # latest GOIDs kept for replay: bounds memory and checkpoints
PENDING_CAPACITY = 10_000  # goals waiting for their tries; the oldest go when episodes were lost
DENSITY_SAMPLES = 1_000  # generated goals of the density estimate (figures)


def _mlp(inputs: int, hidden: int, outputs: int, activation: type[nn.Module], generator: torch.Generator):
    net = nn.Sequential(
        nn.Linear(inputs, hidden), activation(), nn.Linear(hidden, hidden), activation(), nn.Linear(hidden, outputs)
    )
    for layer in net:
        if isinstance(layer, nn.Linear):  # Xavier weights and zero biases, as rllab-curriculum's dense layers
            nn.init.xavier_uniform_(layer.weight, generator=generator)
            nn.init.zeros_(layer.bias)
    return net


class _LeakyReLU(nn.LeakyReLU):
    def __init__(self) -> None:
        super().__init__(0.1)  # rllab-curriculum's discriminator slope


class GoalGANTeacher(BoxTeacher):
    """GoalGAN goal teacher: an LSGAN (torch, CPU) trained to generate goals of intermediate difficulty.

    Args:
        dim: box dimension.
        rng: numpy stream of the teacher's choices; it also seeds the torch generator of the
            networks' initialisation, the GAN's noise and its training batches.
        goid_low, goid_high: a goal's mean success in ``[goid_low, goid_high]`` makes it a GOID.
        rollouts_per_goal: tries of each new goal before it is labelled.
        p_old: share of new goals replayed from earlier GOIDs.
        goal_noise: std of the Gaussian noise on generated and replayed goals (box units).
        update_size: labelled goals per GAN training.
        iterations: discriminator and generator steps per training.
        noise_dim, hidden: generator input size; hidden units of both 2-hidden-layer networks.
        lr: Adam learning rate of both networks.
    """

    def __init__(
        self,
        dim: int,
        rng: np.random.Generator,
        goid_low: float = 0.1,
        goid_high: float = 0.9,
        rollouts_per_goal: int = 2,
        p_old: float = 0.2,
        goal_noise: float = 0.05,
        update_size: int = 100,
        iterations: int = 200,
        noise_dim: int = 4,
        hidden: int = 256,
        lr: float = 1e-3,
    ) -> None:
        super().__init__(dim, rng)
        self.goid_low, self.goid_high, self.p_old = float(goid_low), float(goid_high), float(p_old)
        self.rollouts_per_goal, self.goal_noise = int(rollouts_per_goal), float(goal_noise)
        self.update_size, self.iterations, self.noise_dim = int(update_size), int(iterations), int(noise_dim)
        self.torch_rng = torch.Generator().manual_seed(int(rng.integers(2**62)))
        self.generator = nn.Sequential(_mlp(self.noise_dim, hidden, self.dim, nn.ReLU, self.torch_rng), nn.Sigmoid())
        self.discriminator = _mlp(self.dim, hidden, 1, _LeakyReLU, self.torch_rng)
        self.g_optimizer = torch.optim.Adam(self.generator.parameters(), lr=lr)
        self.d_optimizer = torch.optim.Adam(self.discriminator.parameters(), lr=lr)
        self.queue = np.zeros((0, self.dim))  # further tries of proposed goals, proposed first
        self.pending: dict[bytes, list[float]] = {}  # float32 goal bytes -> successes so far, oldest goal first
        self.goals: list[np.ndarray] = []  # labelled goals since the last training
        self.labels: list[bool] = []
        self.old_goals = np.zeros((0, self.dim))  # earlier GOIDs, for replay
        self.trainings, self.skipped = 0, 0
        # 0 until the first training set, not NaN: metric sinks and checks expect finite values
        self.d_loss = self.g_loss = 0.0
        self.goid_share = 0.0  # share of GOIDs among the last training set

    # ------------------------------------------------------------------ GAN
    def _noise(self, n: int) -> torch.Tensor:
        return torch.randn(n, self.noise_dim, generator=self.torch_rng)

    def _score(self, goals: torch.Tensor) -> torch.Tensor:
        return self.discriminator(2.0 * goals - 1.0).squeeze(-1)  # centred input: better-conditioned first layer

    @torch.no_grad()
    def generate(self, n: int) -> np.ndarray:
        """``n`` goals of the generator, without the proposal noise (uniform before the first training)."""
        if self.trainings == 0:
            return self.rng.random((n, self.dim))
        return self.generator(self._noise(n)).double().numpy()

    def train_gan(self, goals: np.ndarray, labels: np.ndarray) -> None:
        """``iterations`` LSGAN steps on labelled goals ``[m, dim]`` (labels 1 = GOID), batches of :data:`BATCH_SIZE`."""
        x_all = torch.as_tensor(goals, dtype=torch.float32)
        target_all = torch.as_tensor(labels, dtype=torch.float32) * 2.0 - 1.0  # GOID -> b = 1, others -> a = -1
        for _ in range(self.iterations):
            idx = torch.randint(len(x_all), (BATCH_SIZE,), generator=self.torch_rng)
            fake = self.generator(self._noise(BATCH_SIZE))
            # equal weight to labelled and generated goals: rllab's mean over their concatenation
            d_loss = 0.5 * ((self._score(x_all[idx]) - target_all[idx]).square().mean())
            d_loss = d_loss + 0.5 * (self._score(fake.detach()) + 1.0).square().mean()  # generated -> a = -1
            self.d_optimizer.zero_grad()
            d_loss.backward()
            self.d_optimizer.step()
            g_loss = self._score(fake).square().mean()  # generated -> c = 0: at the GOIDs' border
            self.g_optimizer.zero_grad()
            g_loss.backward()
            self.g_optimizer.step()
        self.d_loss, self.g_loss = d_loss.item(), g_loss.item()
        self.trainings += 1

    def _label(self, goal: np.ndarray, successes: list[float]) -> None:
        mean = float(np.mean(successes))
        goid = self.goid_low <= mean <= self.goid_high
        self.goals.append(goal)
        self.labels.append(goid)
        if goid:
            self.old_goals = np.concatenate([self.old_goals, goal[None]])[-OLD_GOALS_CAPACITY:]
        if len(self.goals) >= self.update_size:
            labels = np.array(self.labels, dtype=np.float64)
            self.goid_share = float(labels.mean())
            if labels.any():  # all-negative sets teach the generator nothing (TeachMyAgent skips them too)
                self.train_gan(np.stack(self.goals), labels)
            else:
                self.skipped += 1
            self.goals, self.labels = [], []

    # ------------------------------------------------------------------ teacher interface
    def sample(self, n: int) -> np.ndarray:
        taken, self.queue = self.queue[:n], self.queue[n:]
        m = n - len(taken)
        # every draw is made for all m new goals, whichever kind each is: fewer branches on the stream
        replay = (self.rng.random(m) < self.p_old) & (len(self.old_goals) > 0)
        old = self.old_goals[self.rng.integers(len(self.old_goals), size=m)] if len(self.old_goals) else 0.0
        base = np.where(replay[:, None], old, self.generate(m))
        # the untrained generator's uniform goals get no noise: clipped noise would pile goals on the faces
        noisy = replay[:, None] | (self.trainings > 0)
        fresh = np.clip(base + noisy * self.rng.normal(0.0, self.goal_noise, (m, self.dim)), 0.0, 1.0)
        # tiled, not repeated per goal: the next batches of envs retry this whole batch, goal for goal
        self.queue = np.concatenate([self.queue, np.tile(fresh, (self.rollouts_per_goal - 1, 1))])
        return np.concatenate([taken, fresh])

    def update(self, points: np.ndarray, returns: np.ndarray, success: np.ndarray) -> None:
        # float32 keys: the value the goal space reports, identical for every try of a goal
        points = np.asarray(points, dtype=np.float32).reshape(-1, self.dim)
        for point, s in zip(points, np.asarray(success, dtype=np.float64).reshape(-1)):
            key = point.tobytes()
            tries = self.pending.setdefault(key, [])
            tries.append(float(s))
            if len(tries) >= self.rollouts_per_goal:
                del self.pending[key]  # a goal proposed again later (a collision) starts afresh
                self._label(point.astype(np.float64), tries)
        while len(self.pending) > PENDING_CAPACITY:
            del self.pending[next(iter(self.pending))]  # dicts keep insertion order: the oldest goal

    @torch.no_grad()
    def density(self, points: np.ndarray) -> np.ndarray:
        """A Gaussian-kernel estimate of the proposal density (uniform before the first training).

        Kernels of std ``goal_noise`` (at least 0.02) on :data:`DENSITY_SAMPLES` generated goals
        and on the latest replayable GOIDs, weighted ``1 - p_old`` and ``p_old``. The generated
        goals come from a fixed private noise, so figures leave the teacher's streams untouched.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, self.dim)
        if self.trainings == 0:
            return np.ones(len(points))
        noise = torch.randn(DENSITY_SAMPLES, self.noise_dim, generator=torch.Generator().manual_seed(0))
        h = max(self.goal_noise, 0.02)

        def kde(centres: np.ndarray) -> np.ndarray:
            sq = ((points[:, None, :] - centres[None]) ** 2).sum(-1)
            return np.exp(-0.5 * sq / h**2).mean(-1) / (2 * np.pi * h**2) ** (self.dim / 2)

        density = kde(self.generator(noise).double().numpy())
        if len(self.old_goals):
            density = (1 - self.p_old) * density + self.p_old * kde(self.old_goals[-DENSITY_SAMPLES:])
        return density

    def metrics(self) -> dict[str, float]:
        return {
            "gan_trainings": float(self.trainings),
            "gan_skipped": float(self.skipped),
            "goid_share": self.goid_share,
            "old_goals": float(len(self.old_goals)),
            "d_loss": self.d_loss,
            "g_loss": self.g_loss,
        }

    def state_dict(self) -> dict:
        pending = [np.frombuffer(key, dtype=np.float32) for key in self.pending]
        return {
            "generator": self.generator.state_dict(),
            "discriminator": self.discriminator.state_dict(),
            "g_optimizer": self.g_optimizer.state_dict(),
            "d_optimizer": self.d_optimizer.state_dict(),
            "torch_rng": self.torch_rng.get_state(),
            "queue": torch.as_tensor(self.queue),
            "pending_goals": torch.as_tensor(np.stack(pending) if pending else np.zeros((0, self.dim), np.float32)),
            "pending_tries": [list(tries) for tries in self.pending.values()],
            "goals": torch.as_tensor(np.stack(self.goals) if self.goals else np.zeros((0, self.dim))),
            "labels": list(self.labels),
            "old_goals": torch.as_tensor(self.old_goals),
            "trainings": self.trainings,
            "skipped": self.skipped,
            "losses": [self.d_loss, self.g_loss, self.goid_share],
        }

    def load_state_dict(self, state: dict) -> None:
        self.generator.load_state_dict(state["generator"])
        self.discriminator.load_state_dict(state["discriminator"])
        self.g_optimizer.load_state_dict(state["g_optimizer"])
        self.d_optimizer.load_state_dict(state["d_optimizer"])
        self.torch_rng.set_state(state["torch_rng"])
        self.queue = state["queue"].double().numpy().reshape(-1, self.dim).copy()
        goals = state["pending_goals"].to(torch.float32).numpy().reshape(-1, self.dim)
        self.pending = {g.tobytes(): list(t) for g, t in zip(goals, state["pending_tries"])}
        self.goals = list(state["goals"].double().numpy().reshape(-1, self.dim).copy())
        self.labels = [bool(b) for b in state["labels"]]
        self.old_goals = state["old_goals"].double().numpy().reshape(-1, self.dim).copy()
        self.trainings, self.skipped = int(state["trainings"]), int(state["skipped"])
        self.d_loss, self.g_loss, self.goid_share = (float(v) for v in state["losses"])


def make_goal_gan_curriculum(cfg, env, *, device="cpu", keys: GoalKeys = DEFAULT_KEYS, **_) -> BoxTeacherCurriculum:
    """Build GoalGAN from ``cfg.curriculum`` (``goid_*``, ``gan_*``) in the env's goal box; its GAN runs on CPU."""
    c = cfg.curriculum

    def make_teacher(dim, rng):
        return GoalGANTeacher(
            dim,
            rng,
            goid_low=c.goid_low,
            goid_high=c.goid_high,
            rollouts_per_goal=c.gan_rollouts_per_goal,
            p_old=c.gan_p_old,
            goal_noise=c.gan_goal_noise,
            update_size=c.gan_update_size,
            iterations=c.gan_iterations,
            noise_dim=c.gan_noise_dim,
            hidden=c.gan_hidden,
            lr=c.gan_lr,
        )

    return BoxTeacherCurriculum.in_goal_box(cfg, env, GOAL_GAN_SALT, make_teacher, keys=keys, device=device)
