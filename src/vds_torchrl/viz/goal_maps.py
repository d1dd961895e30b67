"""The data of the goal-space figures: per-goal success, ``Q`` and goal distribution of a run.

For the 2-d mazes, :func:`maze_goal_maps` evaluates a ``grid x grid`` lattice of goals
covering ``[-1, 1]^2`` (pixel centres; goals inside wall cells are masked):

(i)   success of the current deterministic policy per goal: every grid goal gets its own
      env of one fresh batched :class:`~vds_torchrl.envs.maze.MazeEnv`, whose goal is set
      through the goal-override contract, and the success of the last of ``T`` steps is
      kept (the same definition as ``eval/success_rate``);
(ii)  ``Q(s0, pi(s0, g), g)`` at the start state: the mean over the VDS value ensemble when
      the curriculum has one, otherwise the agent's critic;
(iii) the goal distribution of the curriculum restricted to the grid goals,
      ``p = f(std) / sum f(std)`` with the curriculum's own ``f`` (VDS), the teacher's own
      density (``goal_density``: GMMs, RIAC regions, GAN, KDE), uniform for
      ``curriculum=uniform``, with the last 50 training goals.

For the Ant mazes (``env=ant_umaze``, ``env=ant_open``) the same three maps over the maze's
free cells in metres are :func:`vds_torchrl.viz.ant_goal_maps.ant_goal_maps`, built from the
pieces here.

For the Fetch tasks (3-d goals), :func:`fetch_goal_maps` scores candidate goals drawn by the
training env's own ``sample_goal_candidates`` at a fresh reset state by ``Q`` and by ``p``.

Computing the maps never changes the course of training: every random stream it touches
(torch, numpy, python, the training env's goal streams) is restored afterwards
(:func:`preserved_rng`). The drawing is :mod:`vds_torchrl.viz.heatmaps`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from vds_torchrl.trainers.checkpoint import rng_state, set_rng_state

__all__ = [
    "RECENT_GOALS",
    "FetchGoalMaps",
    "MazeGoalMaps",
    "fetch_goal_maps",
    "frontier_mass",
    "frontier_report",
    "goal_distribution",
    "goal_values",
    "grid_goals",
    "lattice_panels",
    "is_fetch",
    "maze_goal_maps",
    "policy_success",
    "preserved_rng",
    "recent_training_goals",
]

RECENT_GOALS = 50  # the paper's "most recent 50 training goals"


# ---------------------------------------------------------------------------- data
@dataclass
class MazeGoalMaps:
    """The three maze maps on a ``grid x grid`` lattice; entry ``[i, j]`` is goal ``(axis[i], axis[j])``.

    ``x[0]`` (the maze row) runs along the first array axis, ``x[1]`` (the column) along the
    second, so the arrays read like the layout drawings of SPEC section 4. ``success``, ``q``
    and ``probability`` are NaN at goals inside walls; ``probability`` sums to 1 over the rest.
    """

    maze: str
    axis: np.ndarray  # [grid] goal coordinate of each row/column of the maps
    goals: np.ndarray  # [grid, grid, 2]
    free: np.ndarray  # [grid, grid] bool: goal lies in a free cell
    success: np.ndarray  # [grid, grid] 0/1 last-step success of the deterministic policy
    q: np.ndarray  # [grid, grid] Q(s0, pi(s0, g), g): ensemble mean or critic
    probability: np.ndarray  # [grid, grid] goal distribution over the free grid goals
    std: np.ndarray | None  # [grid, grid] ensemble std (None without an ensemble)
    q_label: str
    distribution_label: str
    recent_goals: np.ndarray  # [n <= 50, 2] last training goals, oldest first
    start: np.ndarray  # [2] the start position s0
    layout: np.ndarray  # [13, 13] bool walls


@dataclass
class FetchGoalMaps:
    """Candidate goals of a Fetch task at one reset state, with their ``Q`` and probability."""

    env_id: str
    candidates: np.ndarray  # [N, 3]
    q: np.ndarray  # [N]
    probability: np.ndarray  # [N], sums to 1
    std: np.ndarray | None  # [N] ensemble std (None without an ensemble)
    q_label: str
    distribution_label: str
    recent_goals: np.ndarray  # [n <= 50, 3]
    start: np.ndarray  # [3] achieved goal at the reset state (gripper or object)


# ---------------------------------------------------------------------------- pieces
def grid_goals(grid: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(axis [grid], goals [grid, grid, 2])``: pixel centres of a ``grid x grid`` tiling of ``[-1, 1]^2``.

    Pixel centres rather than ``linspace(-1, 1)``: the image then covers exactly the maze
    square and no sample sits on the (always walled) border line.
    """
    if grid < 2:
        raise ValueError(f"grid must be >= 2, got {grid}")
    axis = -1.0 + (torch.arange(grid, dtype=torch.float32) + 0.5) * (2.0 / grid)
    goals = torch.stack(torch.meshgrid(axis, axis, indexing="ij"), dim=-1)
    return axis, goals


def _ensemble(trainer):
    return getattr(trainer.curriculum, "ensemble", None)


@torch.no_grad()
def goal_values(
    trainer, observation: torch.Tensor, goals: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor | None, str]:
    """``(q [G], std [G] or None, label)`` of ``Q(s0, pi(s0, g), g)`` for one state ``observation [obs_dim]``.

    With a value ensemble (VDS): mean and population std over the members, computed by the
    same :func:`~vds_torchrl.curriculum.vds.value_disagreement` the curriculum samples with.
    Without one: the agent's critic, and no std.
    """
    keys, policy = trainer.keys, trainer.agent.policy
    goals = goals.to(trainer.device)
    observation = observation.to(trainer.device)
    ensemble = _ensemble(trainer)
    if ensemble is not None:
        from vds_torchrl.curriculum.vds_proposal import value_disagreement

        std, q = value_disagreement(ensemble, policy, observation[None], goals[None], keys)
        return q[0], std[0], f"mean Q over the {ensemble.num_members} ensemble members"
    obs = observation.expand(goals.shape[0], observation.shape[-1])
    td = TensorDict({keys.observation: obs, keys.desired_goal: goals}, batch_size=goals.shape[:1], device=goals.device)
    trainer.agent.critic(policy(td))  # the policy also writes the normalised input the critic reads
    return td.get(keys.state_action_value).squeeze(-1), None, "critic Q (no value ensemble)"


def goal_distribution(
    trainer, std: torch.Tensor | None, n: int, device=None, goals: torch.Tensor | None = None
) -> tuple[torch.Tensor, str]:
    """``(p [n], label)``: the curriculum's sampling distribution restricted to ``n`` given goals.

    VDS: ``f(std) / sum f(std)`` with the curriculum's ``f`` (and its uniform fallback when
    all weights vanish); a curriculum with a ``goal_density(goals)`` (GMM density, RIAC regions,
    GAN or KDE density) is normalised over ``goals``; any other samples the env's own uniform goals.
    """
    f = getattr(getattr(trainer.curriculum, "transform", None), "f", None)
    if std is not None and f is not None:
        from vds_torchrl.curriculum.vds_proposal import goal_probabilities

        name = getattr(trainer.curriculum.transform, "disagreement", "f")
        return goal_probabilities(std, f), f"VDS: p ∝ f(std), f = {name}"
    density = getattr(trainer.curriculum, "goal_density", None)
    if density is not None and goals is not None:
        d = density(goals).to(device=device, dtype=torch.float32).clamp_min(0)
        total = d.sum()
        if torch.isfinite(total) and total > 0:
            return d / total, f"{trainer.curriculum.name}: its goal density"
    return torch.full((n,), 1.0 / n, device=device), f"{trainer.curriculum.name}: uniform goals"


def recent_training_goals(trainer, n: int = RECENT_GOALS) -> torch.Tensor:
    """The last ``n`` training goals ``[<= n, goal_dim]``, oldest first (on CPU).

    The VDS curriculum keeps the goals it chose; for other curricula they are the goals of
    the last ``n`` episodes written to the replay buffer (its ring order).
    """
    recent = getattr(trainer.curriculum, "recent_goals", None)
    if recent is not None:
        return recent[-n:].detach().cpu()
    replay = trainer.replay
    size = len(replay)
    goal_dim = getattr(trainer.base_env, "goal_dim", 0)
    if size == 0:
        return torch.zeros(0, goal_dim)
    m = min(n, size)
    capacity = replay._storage.max_size
    rows = (replay.write_count - m + torch.arange(m)) % capacity
    episodes = replay._storage.get(rows)  # [m, T + 1]: the goal is constant within an episode
    return episodes.get(trainer.keys.desired_goal)[:, 0].detach().cpu()


@torch.no_grad()
def policy_success(trainer, goals: torch.Tensor) -> torch.Tensor:
    """Last-step success ``[G]`` (bool) of ``trainer.agent.policy`` from the start state towards each maze goal.

    One fresh copy of the run's task (a :class:`MazeEnv`, or one Ant per goal for the Ant
    mazes) with one env per goal rolls all goals out together for
    ``trainer.T`` steps; the goals enter through the goal-override contract (the env reads
    ``desired_goal`` from each step's input tensordict), exactly as curriculum goals do.
    """
    from vds_torchrl.envs.factory import make_env

    # one copy of the run's own task per goal, built the one way every env is built; a fixed seed makes
    # the map of a checkpoint the same every time it is drawn (the Ants' start noise)
    env = make_env(
        trainer.cfg.env.id,
        num_envs=goals.shape[0],
        seed=0,
        max_episode_steps=trainer.T,
        device=trainer.device,
        keys=trainer.keys,
    )
    try:
        td = env.reset()
        td.set(trainer.keys.desired_goal, goals.to(env.device, torch.float32))
        rollout = env.rollout(
            trainer.T, trainer.agent.policy, tensordict=td, auto_reset=False, break_when_any_done=False
        )
        return rollout.get(("next", trainer.keys.is_success))[:, -1].reshape(-1)
    finally:
        env.close()  # simulator envs (the Ant mazes: one MuJoCo Ant per goal) free their simulators now


@contextlib.contextmanager
def preserved_rng(trainer) -> Iterator[None]:
    """Restore every random stream rendering may touch (global RNGs, the training env's streams).

    Building a fresh maze env draws its seeds from torch's global RNG and the Fetch figure
    resets the training env; without this, switching ``viz.every`` on would change the run.
    """
    global_state = rng_state()
    cuda_state = torch.cuda.get_rng_state_all() if torch.cuda.is_available() and torch.cuda.is_initialized() else None
    env = trainer.base_env
    env_state = env.rng_state() if hasattr(env, "rng_state") else None
    try:
        yield
    finally:
        set_rng_state(global_state)
        if cuda_state is not None:
            torch.cuda.set_rng_state_all(cuda_state)
        if env_state is not None:
            env.set_rng_state(env_state)


# ---------------------------------------------------------------------------- maps
@torch.no_grad()
def maze_goal_maps(trainer, grid: int = 41) -> MazeGoalMaps:
    """Compute the three maze maps for the trainer's current policy, critic/ensemble and curriculum."""
    family = trainer.base_env.family
    axis, goals = grid_goals(grid)
    free = family.is_free(goals)  # [grid, grid]
    start = family.start.to(torch.float32)  # observation = position, so s0 is the start position
    return MazeGoalMaps(
        maze=family.maze_name,
        axis=axis.numpy(),
        goals=goals.numpy(),
        **lattice_panels(trainer, free, goals[free], start),
        start=start.numpy(),
        layout=family.layout.numpy(),
    )


@torch.no_grad()
def lattice_panels(trainer, free: torch.Tensor, free_goals: torch.Tensor, observation: torch.Tensor) -> dict:
    """The panels every lattice figure shares (2-d and Ant mazes), NaN off the ``free`` mask.

    ``free_goals`` are the lattice goals where ``free`` is set, in its order; ``observation`` is s0.
    """
    with preserved_rng(trainer):
        success = policy_success(trainer, free_goals)
    q, std, q_label = goal_values(trainer, observation, free_goals)
    p, p_label = goal_distribution(trainer, std, free_goals.shape[0], device=q.device, goals=free_goals)
    mask = free.numpy()

    def scatter(values: torch.Tensor) -> np.ndarray:
        out = np.full(mask.shape, np.nan, dtype=np.float64)
        out[mask] = values.detach().double().cpu().numpy()
        return out

    return {
        "free": mask,
        "success": scatter(success.float()),
        "q": scatter(q),
        "probability": scatter(p),
        "std": None if std is None else scatter(std),
        "q_label": q_label,
        "distribution_label": p_label,
        "recent_goals": recent_training_goals(trainer).numpy(),
    }


def _near(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    """Grid points within ``steps`` 8-neighbour steps of ``mask`` (the mask itself included)."""
    for _ in range(steps):
        padded = np.pad(mask, 1, constant_values=False)
        n, m = mask.shape
        mask = np.any([padded[1 + di : 1 + di + n, 1 + dj : 1 + dj + m] for di in (-1, 0, 1) for dj in (-1, 0, 1)], 0)
    return mask


def _solved_split(maps: MazeGoalMaps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(free, solved, unsolved)`` grid masks: free goals the policy reaches, and those it does not."""
    solved = maps.free & (np.nan_to_num(maps.success) > 0.5)
    return maps.free, solved, maps.free & ~solved


def frontier_mass(maps: MazeGoalMaps) -> tuple[float, float]:
    """``(mass, share)``: the curriculum's probability on the frontier of the solved region, and the
    share of free grid goals that the frontier holds (the mass a uniform curriculum puts there).

    Frontier: the free grid goals whose 3 x 3 neighbourhood of free goals holds both a goal the
    policy reaches and one it does not (the rim of the solved region, on both sides). ``mass / share``
    above 1 is the paper's Figure 4 claim: VDS samples where the policy is learning.
    """
    free, solved, unsolved = _solved_split(maps)
    frontier = free & _near(solved) & _near(unsolved)
    mass = float(np.nan_to_num(maps.probability)[frontier].sum())
    return mass, float(frontier.sum() / max(1, free.sum()))


def frontier_report(maps: MazeGoalMaps) -> dict[str, float]:
    """Where the goal distribution puts its mass, relative to uniform goals (1.0: as uniform; NaN: empty region).

    ``frontier`` (see :func:`frontier_mass`), ``deep_inside`` (solved goals >= 4 grid steps from any unsolved
    one), ``just_outside`` (unsolved goals within 2 steps of a solved one): each region's mass divided by its
    share of the free goals; ``solved_share``; ``corr_p_q``: correlation of the distribution with the mean Q.
    """
    free, solved, unsolved = _solved_split(maps)
    p = np.nan_to_num(maps.probability)
    regions = {
        "frontier": free & _near(solved) & _near(unsolved),
        "deep_inside": solved & ~_near(unsolved, 3),
        "just_outside": unsolved & _near(solved, 2),
    }
    report = {"solved_share": float(solved.sum() / max(1, free.sum()))}
    for name, region in regions.items():
        share = region.sum() / max(1, free.sum())
        report[f"{name}_share"] = float(share)
        report[f"{name}_vs_uniform"] = float(p[region].sum() / share) if share else float("nan")
    q = np.nan_to_num(maps.q)[free]
    report["corr_p_q"] = float(np.corrcoef(p[free], q)[0, 1]) if q.std() > 0 and p[free].std() > 0 else float("nan")
    return report


def is_fetch(env) -> bool:
    """A gymnasium-robotics Fetch env (3-d goals drawn around the gripper's initial position)."""
    sims = getattr(env, "simulators", None)
    return bool(sims) and hasattr(sims[0], "initial_gripper_xpos") and getattr(env, "goal_dim", None) == 3


@torch.no_grad()
def fetch_goal_maps(trainer, n: int = 1681) -> FetchGoalMaps:
    """``n`` candidate goals of the first training env at a fresh reset state, with ``Q`` and ``p``.

    The candidates come from ``trainer.base_env.sample_goal_candidates``, the sampler VDS
    proposes from, so ``p`` is the distribution the next proposal would draw from
    (normalised over these ``n`` instead of ``curriculum.n_candidates`` candidates).
    """
    env, keys = trainer.base_env, trainer.keys
    with preserved_rng(trainer):
        # a reset state, as at a proposal; the next collection resets the env again anyway
        td = env.reset()
        candidates = env.sample_goal_candidates(n)[0]  # [n, 3]
    observation = td.get(keys.observation)[0]
    q, std, q_label = goal_values(trainer, observation, candidates)
    p, p_label = goal_distribution(trainer, std, n, device=q.device, goals=candidates)
    return FetchGoalMaps(
        env_id=getattr(env, "env_id", type(env).__name__),
        candidates=candidates.cpu().numpy(),
        q=q.double().cpu().numpy(),
        probability=p.double().cpu().numpy(),
        std=None if std is None else std.double().cpu().numpy(),
        q_label=q_label,
        distribution_label=p_label,
        recent_goals=recent_training_goals(trainer).numpy(),
        start=td.get(keys.achieved_goal)[0].cpu().numpy(),
    )
