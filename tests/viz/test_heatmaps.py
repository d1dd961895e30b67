"""Goal-space figures (paper Figure 4): the maps (mazes, Ant, Fetch), PNGs, the checkpoint command, wandb images."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import step_mdp

from vds_torchrl.curriculum.vds import goal_probabilities, value_disagreement
from vds_torchrl.envs.maze import MazeEnv, cell_index
from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.metrics import MetricsSink
from vds_torchrl.viz import heatmaps
from vds_torchrl.viz.ant_goal_maps import ANT_MAX_GRID, ant_lattice
from vds_torchrl.viz.callbacks import GoalFigures, run_callbacks
from vds_torchrl.viz.goal_maps import preserved_rng
from vds_torchrl.viz.heatmaps import ant_goal_maps, fetch_goal_maps, main, maze_goal_maps, render_goal_figures

TINY = ["debug=smoke", "logger=none", "algo.hidden=32"]
MAZE_VDS = [*TINY, "env=maze_a", "curriculum=vds", "viz.every=1", "viz.grid=9"]


def compose(overrides):
    """``conf/config.yaml`` composed as ``vds-train`` does (the ``compose`` fixture of tests/conftest.py)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from vds_torchrl.cli import config_dir
    from vds_torchrl.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


def read_png(path):
    import matplotlib.image

    return matplotlib.image.imread(path)


@pytest.fixture(scope="module")
def maze_run(tmp_path_factory):
    """One tiny maze_a VDS run with figures on (trained once for the whole module)."""
    run_dir = tmp_path_factory.mktemp("maze_vds")
    cfg = compose(MAZE_VDS)
    trainer = Trainer(cfg, run_dir, callbacks=run_callbacks(cfg))
    history = trainer.train()
    return trainer, run_dir, history


def direct_success(trainer, goals: torch.Tensor) -> torch.Tensor:
    """Success after each of the ``T`` steps, ``[T, G]`` (bool), by an explicit step loop (no ``rollout``)."""
    k = trainer.keys
    env = MazeEnv(trainer.base_env.maze_name, num_envs=goals.shape[0], max_episode_steps=trainer.T)
    td = env.reset()
    td.set(k.desired_goal, goals)
    steps = []
    with torch.no_grad():
        for _ in range(trainer.T):
            td = env.step(trainer.agent.policy(td))
            steps.append(td.get(("next", k.is_success)).reshape(-1))
            td = step_mdp(td)
    return torch.stack(steps)


def overshooting_policy(keys, turn_at: float = 0.0) -> TensorDictModule:
    """A scripted policy: full speed along ``+x[0]`` (down maze A's free column 1) until ``x[0] >= turn_at``,
    then back: it passes the goals on its way, then oscillates around ``turn_at`` for the rest of the episode."""

    def act(obs: torch.Tensor) -> torch.Tensor:
        down = torch.where(obs[..., :1] < turn_at, 1.0, -1.0)
        return torch.cat([down, torch.zeros_like(down)], dim=-1)

    return TensorDictModule(act, in_keys=[keys.observation], out_keys=[keys.action])


# ---------------------------------------------------------------------------- mazes
def test_training_writes_the_figure(maze_run):
    trainer, run_dir, history = maze_run
    png = run_dir / "figures" / "goal_space_epoch0001.png"
    assert png.is_file()
    image = read_png(png)
    assert image.ndim == 3 and image.shape[1] > 2 * image.shape[0]  # three panels side by side
    assert len(history) == 1


def test_success_panel_equals_a_direct_rollout(maze_run, monkeypatch):
    """The panel is the LAST-step success: a scripted policy meets some goals only at the first step,
    some only part-way, some at the end, and the panel must agree with a direct rollout's last step only."""
    trainer = maze_run[0]
    monkeypatch.setattr(trainer.agent, "policy", overshooting_policy(trainer.keys))
    maps = maze_goal_maps(trainer, grid=41)  # fine enough that goals lie within 0.1 of the path (x[1] = -0.77)
    goals = torch.as_tensor(maps.goals[maps.free])
    steps = direct_success(trainer, goals).numpy()  # [T, G]
    first, any_step, last = steps[0], steps.any(0), steps[-1]
    panel = maps.success[maps.free]
    np.testing.assert_array_equal(panel, last.astype(float))
    # the scripted path separates the three definitions, so agreeing with `last` is evidence
    assert 0 < last.sum() < last.size
    assert (first & ~last).any()  # met at the first step, left behind
    assert (any_step & ~first & ~last).any()  # passed on the way only
    assert (last & ~first).any()  # reached only later
    assert (panel != first).any() and (panel != any_step).any()


def test_success_panel_follows_the_goals(maze_run, monkeypatch):
    """A policy that never moves succeeds exactly on the goals within 0.1 of the start."""
    trainer = maze_run[0]
    k = trainer.keys
    still = TensorDictModule(lambda obs: torch.zeros_like(obs), in_keys=[k.observation], out_keys=[k.action])
    monkeypatch.setattr(trainer.agent, "policy", still)
    maps = maze_goal_maps(trainer, grid=41)
    near = np.linalg.norm(maps.goals - maps.start, axis=-1) < 0.1
    assert 3 <= near.sum() < 40
    np.testing.assert_array_equal(maps.success[maps.free], near[maps.free].astype(float))


def test_walls_masked_and_probability_sums_to_one(maze_run):
    trainer = maze_run[0]
    maps = maze_goal_maps(trainer, grid=9)
    idx = cell_index(torch.as_tensor(maps.goals)).numpy()
    free = ~maps.layout[idx[..., 0], idx[..., 1]]
    np.testing.assert_array_equal(maps.free, free)
    assert 0 < free.sum() < free.size
    for panel in (maps.success, maps.q, maps.probability, maps.std):
        np.testing.assert_array_equal(np.isnan(panel), ~free)
    assert np.nansum(maps.probability) == pytest.approx(1.0, abs=1e-6)
    assert "VDS" in maps.distribution_label and "ensemble" in maps.q_label


def test_q_and_probability_panels_are_the_curriculums(maze_run):
    """(ii) is the ensemble mean at s0, (iii) is f(std)/sum f(std) with the curriculum's f."""
    trainer = maze_run[0]
    maps = maze_goal_maps(trainer, grid=9)
    goals = torch.as_tensor(maps.goals[maps.free], dtype=torch.float32)
    s0 = MazeEnv("A", num_envs=1).reset().get("observation")  # a reset env's observation is the start
    std, q = value_disagreement(trainer.curriculum.ensemble, trainer.agent.policy, s0, goals[None])
    np.testing.assert_allclose(maps.q[maps.free], q[0].double().numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(maps.std[maps.free], std[0].double().numpy(), rtol=1e-5, atol=1e-7)
    p = goal_probabilities(std[0], trainer.curriculum.transform.f)
    np.testing.assert_allclose(maps.probability[maps.free], p.double().numpy(), rtol=1e-5, atol=1e-9)
    recent = trainer.curriculum.recent_goals
    np.testing.assert_array_equal(maps.recent_goals, recent.numpy())
    assert len(recent) == 4  # 2 cycles x 2 envs chose 4 goals


def test_uniform_curriculum(tmp_path):
    """Without an ensemble: critic Q, uniform p, and the replay buffer's last episode goals as dots."""
    # without run_callbacks the trainer draws no figure, whatever viz.every says
    trainer = Trainer(compose([*TINY, "env=maze_b", "curriculum=uniform", "viz.every=1"]), tmp_path)
    trainer.train()
    assert not (tmp_path / "figures").exists()
    maps = maze_goal_maps(trainer, grid=9)
    n_free = int(maps.free.sum())
    np.testing.assert_allclose(maps.probability[maps.free], 1.0 / n_free)
    assert maps.std is None and "critic" in maps.q_label and "uniform" in maps.distribution_label
    stored = trainer.replay._storage.get(torch.arange(len(trainer.replay))).get("desired_goal")[:, 0]
    np.testing.assert_array_equal(maps.recent_goals, stored.numpy())
    assert np.isfinite(maps.q[maps.free]).all()
    paths = render_goal_figures(trainer, tmp_path / "figs", 7, grid=9)
    assert [p.name for p in paths] == ["goal_space_epoch0007.png"] and paths[0].is_file()
    # the callback's own rendering: <run>/figures, named by the trainer's epoch
    figures = tmp_path / "figures"
    assert GoalFigures(every=1, grid=9).render(trainer) == [
        figures / "goal_space_epoch0001.png",
        figures / "frontier_epoch0001.json",
    ]


@pytest.mark.parametrize("curriculum", ["alp_gmm", "riac", "goal_gan", "mega"])
def test_third_panel_is_the_curriculums_own_density(tmp_path, curriculum):
    """A teacher's figure shows its goal density (normalised over the free grid goals), not uniform goals."""
    shrink = ["curriculum.fit_every=2", "curriculum.bootstrap_episodes=2", "curriculum.region_max_points=4"]
    cfg = compose([*TINY, "env=maze_a", f"curriculum={curriculum}", "trainer.n_epochs=2", *shrink])
    trainer = Trainer(cfg, tmp_path, callbacks=[])
    trainer.train()
    maps = maze_goal_maps(trainer, grid=9)
    assert "its goal density" in maps.distribution_label
    np.testing.assert_allclose(maps.probability[maps.free].sum(), 1.0, rtol=1e-5)
    goals = torch.as_tensor(maps.goals[maps.free], dtype=torch.float32)
    density = trainer.curriculum.goal_density(goals).numpy()
    np.testing.assert_allclose(maps.probability[maps.free], density / density.sum(), rtol=1e-4, atol=1e-7)
    assert render_goal_figures(trainer, tmp_path / "figs", 2, grid=9)[0].is_file()


@pytest.mark.parametrize("env", ["maze_a", "fetch_reach"])  # fetch: the figure resets the training env
def test_rendering_does_not_change_training(tmp_path, env):
    """Figures every epoch leave the run's metrics and goal streams exactly as without them."""
    runs = []
    for every in (0, 1):
        cfg = compose([*TINY, f"env={env}", "curriculum=vds", "trainer.n_epochs=2", f"viz.every={every}", "viz.grid=9"])
        trainer = Trainer(cfg, tmp_path / str(every), callbacks=run_callbacks(cfg))
        history = trainer.train()
        timings = ("time/", "curriculum/proposal_ms")  # wall-clock numbers differ run to run anyway
        runs.append([{k: v for k, v in h.items() if not k.startswith(timings)} for h in history])
    assert runs[0] == runs[1]
    assert len(list((tmp_path / "1" / "figures").glob("*.png"))) == 2
    assert not (tmp_path / "0" / "figures").exists()
    reports = sorted((tmp_path / "1" / "figures").glob("frontier_epoch*.json"))
    if env.startswith("maze"):  # the frontier measured with every maze figure, from the same maps
        assert [json.loads(r.read_text())["epoch"] for r in reports] == [1, 2]
    else:
        assert not reports


# ---------------------------------------------------------------------------- checkpoint command
def test_checkpoint_command_in_process(maze_run, tmp_path):
    trainer, run_dir, _ = maze_run
    metrics_before = (run_dir / "metrics.jsonl").read_bytes()
    assert main([str(run_dir), "--out", str(tmp_path / "out"), "--grid", "9", "--frontier"]) == 0
    assert (tmp_path / "out" / "goal_space_epoch0001.png").is_file()
    report = json.loads((tmp_path / "out" / "frontier_epoch0001.json").read_text())
    assert report["epoch"] == 1 and 0 <= report["solved_share"] <= 1 and "frontier_vs_uniform" in report
    assert (run_dir / "metrics.jsonl").read_bytes() == metrics_before  # the run folder is left alone
    # the rebuilt trainer is the trained one: same maps, value for value
    loaded = heatmaps.load_trainer(run_dir / "checkpoint.pt", tmp_path / "scratch")
    a, b = maze_goal_maps(trainer, grid=9), maze_goal_maps(loaded, grid=9)
    for name in ("success", "q", "probability", "recent_goals"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-6, atol=1e-9, err_msg=name)


def test_checkpoint_command_cli(maze_run, tmp_path):
    run_dir = maze_run[1]
    for old in (run_dir / "figures").glob("*.png"):
        old.unlink()
    out = subprocess.run(
        [sys.executable, "-m", "vds_torchrl.viz.heatmaps", str(run_dir)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, RL_WARNINGS="0"),
    )
    assert out.returncode == 0, out.stderr[-2000:]
    png = run_dir / "figures" / "goal_space_epoch0001.png"  # default --out: <run>/figures
    assert png.is_file() and str(png) in out.stdout
    assert read_png(png).shape[1] > 2 * read_png(png).shape[0]


def test_checkpoint_command_bad_target(tmp_path, capsys):
    assert main([str(tmp_path)]) == 1
    assert "no checkpoint there" in capsys.readouterr().err


# ---------------------------------------------------------------------------- robotics
def test_fetch_reach_top_down(tmp_path):
    cfg = compose([*TINY, "env=fetch_reach", "curriculum=vds", "viz.every=1", "viz.grid=9"])
    trainer = Trainer(cfg, tmp_path, callbacks=run_callbacks(cfg))
    trainer.train()
    png = tmp_path / "figures" / "goal_space_epoch0001.png"
    assert png.is_file() and read_png(png).ndim == 3
    maps = fetch_goal_maps(trainer, n=81)
    assert maps.candidates.shape == (81, 3) and maps.q.shape == maps.probability.shape == (81,)
    assert maps.probability.sum() == pytest.approx(1.0, abs=1e-6)
    assert maps.recent_goals.shape == (4, 3)


# ---------------------------------------------------------------------------- Ant mazes
ANT = ["debug=smoke", "logger=none", "algo.hidden=16", "env.max_episode_steps=5", "viz.grid=6"]


@pytest.fixture(scope="module")
def ant_run(tmp_path_factory):
    """One tiny ant_umaze VDS run (T = 5) with figures on, trained once for the module."""
    run_dir = tmp_path_factory.mktemp("ant_vds")
    cfg = compose([*ANT, "env=ant_umaze", "curriculum=vds", "viz.every=1"])
    trainer = Trainer(cfg, run_dir, callbacks=run_callbacks(cfg))
    trainer.train()
    yield trainer, run_dir
    trainer.close()


def test_ant_training_writes_the_figure(ant_run, tmp_path):
    trainer, run_dir = ant_run
    png = run_dir / "figures" / "goal_space_epoch0001.png"
    assert png.is_file()
    image = read_png(png)
    assert image.ndim == 3 and image.shape[1] > 2 * image.shape[0]  # three panels side by side
    # the checkpoint command renders Ant run folders too
    assert main([str(run_dir), "--out", str(tmp_path / "out"), "--grid", "6"]) == 0
    assert (tmp_path / "out" / "goal_space_epoch0001.png").is_file()


def test_ant_walls_masked_and_probability_sums_to_one(ant_run):
    trainer = ant_run[0]
    maps = ant_goal_maps(trainer, grid=6)
    assert maps.free.shape == (6, 6) and maps.goals.shape == (6, 6, 2)
    # free exactly where the goal's maze cell (by the simulator's own cell centres) is no wall
    maze = trainer.base_env.simulators[0].maze
    size = maze.maze_size_scaling
    col = np.floor((maps.goals[..., 0] - maps.wall_extent[0]) / size).astype(int)
    row = np.floor((maps.wall_extent[3] - maps.goals[..., 1]) / size).astype(int)
    np.testing.assert_array_equal(maps.free, ~maps.layout[row, col])
    centre = np.array([maze.cell_rowcol_to_xy(np.array([r, c])) for r, c in zip(row.ravel(), col.ravel())])
    assert (np.abs(centre - maps.goals.reshape(-1, 2)) < size / 2).all()  # the drawn walls sit where the cells are
    assert int(maps.free.sum()) == 28 and maps.layout.shape == (5, 5)  # 7 of the U-maze's 9 inner cells, 4 px each
    for panel in (maps.success, maps.q, maps.probability, maps.std):
        np.testing.assert_array_equal(np.isnan(panel), ~maps.free)  # walls NaN, every free goal a value
    assert set(np.unique(maps.success[maps.free])) <= {0.0, 1.0}
    assert np.nansum(maps.probability) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(maps.start, [-4.0, 4.0])  # the start cell (1, 1)
    np.testing.assert_array_equal(maps.recent_goals, trainer.curriculum.recent_goals.numpy())


def test_ant_q_panel_is_the_ensemble_mean_at_a_fresh_reset(ant_run):
    """(ii) is the VDS ensemble's mean Q at the observation of a fresh reset of the training env,
    (iii) is f(std) / sum f(std) with the curriculum's f."""
    trainer = ant_run[0]
    maps = ant_goal_maps(trainer, grid=6)
    with preserved_rng(trainer):  # the same reset the maps saw: same streams, restored afterwards
        s0 = trainer.base_env.reset().get("observation")[:1]
    goals = torch.as_tensor(maps.goals[maps.free], dtype=torch.float32)
    std, q = value_disagreement(trainer.curriculum.ensemble, trainer.agent.policy, s0, goals[None])
    np.testing.assert_allclose(maps.q[maps.free], q[0].double().numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(maps.std[maps.free], std[0].double().numpy(), rtol=1e-5, atol=1e-7)
    p = goal_probabilities(std[0], trainer.curriculum.transform.f)
    np.testing.assert_allclose(maps.probability[maps.free], p.double().numpy(), rtol=1e-5, atol=1e-9)
    assert "ensemble" in maps.q_label and "VDS" in maps.distribution_label
    assert np.ptp(maps.q[maps.free]) > 0  # Q depends on the goal


def test_ant_grid_is_capped_and_cell_aligned():
    """viz.grid=41 would be 1681 Ants: the lattice keeps at most 15 pixels per axis, a whole number per cell."""
    from vds_torchrl.envs.factory import make_env

    for env_id, shape in (("AntMaze_UMaze-v5", (15, 15)), ("AntMaze_Open-v5", (9, 15))):
        env = make_env(env_id, num_envs=1)
        space = env.goal_space()
        env.close()
        x_axis, y_axis, goals = ant_lattice(space, min(41, ANT_MAX_GRID))
        assert goals.shape[:2] == shape and (len(y_axis), len(x_axis)) == shape
        pixel = (space.high - space.low) / torch.tensor([len(x_axis), len(y_axis)])
        assert torch.allclose(pixel[0], pixel[1])  # square pixels
        per_cell = 4.0 / pixel  # cells are 4 m squares
        assert torch.allclose(per_cell, per_cell.round()), per_cell


def test_ant_rendering_does_not_change_training(tmp_path):
    """Ant figures every epoch (rollouts of fresh Ants, a reset of the training env) leave the run unchanged."""
    runs = []
    for every in (0, 1):
        cfg = compose([*ANT, "env=ant_umaze", "curriculum=vds", "trainer.n_epochs=2", f"viz.every={every}"])
        trainer = Trainer(cfg, tmp_path / str(every), callbacks=run_callbacks(cfg))
        history = trainer.train()
        trainer.close()
        timings = ("time/", "curriculum/proposal_ms")  # wall-clock numbers differ run to run anyway
        runs.append([{k: v for k, v in h.items() if not k.startswith(timings)} for h in history])
    assert runs[0] == runs[1]
    assert len(list((tmp_path / "1" / "figures").glob("*.png"))) == 2
    assert not (tmp_path / "0" / "figures").exists()
    assert not list((tmp_path / "1" / "figures").glob("frontier_epoch*.json"))  # mazes only


def test_hand_has_no_figure(tmp_path):
    trainer = Trainer(compose([*TINY, "env=hand_reach"]), tmp_path)
    assert render_goal_figures(trainer, tmp_path / "figs", 1, grid=9) == []
    assert not (tmp_path / "figs").exists()


# ---------------------------------------------------------------------------- wandb images
class FakeRun:
    def __init__(self, fail: bool = False):
        self.logged, self.defined, self.fail = [], [], fail

    def define_metric(self, name, step_metric=None):
        self.defined.append((name, step_metric))

    def log(self, payload, step=None):
        if self.fail:
            raise ConnectionError("wandb is gone")
        self.logged.append(payload)


def fake_wandb_logger(fail: bool = False):
    """torchrl's own WandbLogger, with a fake run in place of ``wandb.init``."""
    from torchrl.record.loggers import WandbLogger

    class FakeWandbLogger(WandbLogger):
        def _create_experiment(self):
            return FakeRun(fail)

    return FakeWandbLogger(exp_name="fake", log_env_packages=False)


def small_png(path):
    import matplotlib.image

    matplotlib.image.imsave(path, np.linspace(0.0, 1.0, 64).reshape(8, 8))
    return path


def test_log_images_to_wandb(tmp_path):
    import wandb

    png = small_png(tmp_path / "goal_space.png")
    MetricsSink(tmp_path).log_image("goal_space", png, step=123)  # no logger: nothing happens
    sink = MetricsSink(tmp_path, {"wandb": fake_wandb_logger()})
    sink.log_image("goal_space", png, step=123)
    sink.log_image("goal_space", png, step=456)
    (first, second) = sink.wandb_run.logged
    assert isinstance(first["viz/goal_space"], wandb.Image) and first["env_steps"] == 123
    assert second["env_steps"] == 456
    assert sink.wandb_run.defined == [("viz/*", "env_steps")]


def test_log_images_to_csv(tmp_path):
    from torchrl.record.loggers.csv import CSVLogger

    (tmp_path / "figures").mkdir()
    png = small_png(tmp_path / "figures" / "goal_space.png")
    sink = MetricsSink(tmp_path, {"csv": CSVLogger(exp_name="csv", log_dir=str(tmp_path))})
    sink.log_image("goal_space", png, step=10)
    sink.log_image("goal_space", png, step=20)
    sink.close()
    assert (tmp_path / "csv" / "images" / "goal_space.csv").read_text() == (
        "10,figures/goal_space.png\n20,figures/goal_space.png\n"
    )


def test_log_images_never_raises(tmp_path, caplog):
    png = small_png(tmp_path / "goal_space.png")
    sink = MetricsSink(tmp_path, {"wandb": fake_wandb_logger()})
    with caplog.at_level(logging.WARNING):
        sink.log_image("goal_space", tmp_path / "missing.png", step=1)  # wandb.Image cannot read it
    assert "image logging failed" in caplog.text and not sink.wandb_run.logged
    caplog.clear()
    sink = MetricsSink(tmp_path, {"wandb": fake_wandb_logger(fail=True)})
    with caplog.at_level(logging.WARNING):
        sink.log_image("goal_space", png, step=2)  # the run itself fails
    assert "image logging failed" in caplog.text and "wandb is gone" in caplog.text


def test_frontier_mass_counts_the_rim_of_the_solved_region():
    """A 5 x 5 free grid solved on its left two columns: the frontier is columns 1 and 2."""
    import numpy as np

    from vds_torchrl.viz.goal_maps import MazeGoalMaps, frontier_mass

    free = np.ones((5, 5), bool)
    success = np.zeros((5, 5))
    success[:, :2] = 1
    p = np.zeros((5, 5))
    p[:, 2] = 0.5 / 5  # half the mass on the unsolved side of the rim
    p[:, 4] = 0.5 / 5  # half far from it
    blank = np.zeros((5, 5))
    maps = MazeGoalMaps("A", blank[0], blank, free, success, blank, p, None, "", "", blank[:0], blank[0, :2], blank)
    mass, share = frontier_mass(maps)
    assert (mass, share) == (pytest.approx(0.5), pytest.approx(10 / 25))
    maps.probability = np.full((5, 5), 1 / 25)  # uniform: mass = share
    assert frontier_mass(maps)[0] == pytest.approx(share)


def test_frontier_report_measures_each_region_against_uniform_goals(tmp_path):
    """A 12 x 12 free grid solved on its left 6 columns, Q falling to the right: all mass on columns 0-2
    (>= 4 steps from the unsolved side) is 4x uniform deep inside, none on the frontier (columns 5-6) or
    just outside (columns 6-7), and follows Q; uniform goals are 1x everywhere."""
    import numpy as np

    from vds_torchrl.viz.goal_maps import MazeGoalMaps, frontier_report

    free = np.ones((12, 12), bool)
    success = np.zeros((12, 12))
    success[:, :6] = 1
    q = -np.tile(np.arange(12.0), (12, 1))
    p = np.zeros((12, 12))
    p[:, :3] = 1 / 36
    blank = np.zeros((12, 12))
    maps = MazeGoalMaps("A", blank[0], blank, free, success, q, p, None, "", "", blank[:0], blank[0, :2], blank)
    report = frontier_report(maps)
    assert report["solved_share"] == 0.5
    shares = {k: report[f"{k}_share"] for k in ("frontier", "deep_inside", "just_outside")}
    assert shares == {"frontier": pytest.approx(2 / 12), "deep_inside": 0.25, "just_outside": pytest.approx(2 / 12)}
    assert report["deep_inside_vs_uniform"] == pytest.approx(4.0)
    assert report["frontier_vs_uniform"] == report["just_outside_vs_uniform"] == 0.0
    assert report["corr_p_q"] > 0.5
    maps.probability = np.full((12, 12), 1 / 144)
    uniform = frontier_report(maps)
    assert all(uniform[f"{k}_vs_uniform"] == pytest.approx(1.0) for k in shares)
