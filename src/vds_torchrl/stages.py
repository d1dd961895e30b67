"""The results stages of ``vds-reproduce``: each a fixed set of ``vds-train -m`` sweeps and how its page is drawn.

A stage's runs go to ``docs/results/<stage>/runs``; :mod:`vds_torchrl.reproduce` runs (or resumes)
them and regenerates the page. Adding a stage is one ``STAGES.register`` call here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from vds_torchrl.registry import Registry

ZOO = "uniform,vds_light,alp_gmm,covar_gmm,riac,goal_gan,mega,omega"
GMM_TEACHERS = "alp_gmm,covar_gmm,riac"  # the paper's Section 5.2 baselines: 5 seeds on the mazes
OTHERS = "goal_gan,mega,omega"  # 3 seeds (the minimum)
MAZES = ("experiment=paper_baselines", "env=maze_a,maze_b,maze_c")
EPOCHS_500K = "trainer.n_epochs=100"  # Fetch: 50 cycles x 2 envs x 50 steps = 5k env steps per epoch
VDS_LIGHT_ON_ROBOTICS = "VDS is `vds_light`: the paper preset's epoch is ~10x HER's here (benchmarks/vds_overhead.py)."


@dataclass(frozen=True)
class Stage:
    """One results page: its sweeps (``vds-train -m`` overrides each) and how it is drawn."""

    title: str  # section title in docs/results/README.md
    sweeps: tuple[tuple[str, ...], ...]  # one tuple of vds-train -m overrides per sweep
    plot_args: tuple[str, ...] = ()  # extra vds-plot arguments
    figures_every: int = 0  # viz.every of the runs (0: no goal-space figures)
    notes: tuple[str, ...] = field(default_factory=tuple)  # printed above the table
    final_eval_episodes: int = 0  # > 0: every finished run's last policy on this many uniform goals (vds-eval)


STAGES: Registry[Stage] = Registry("stage", "stage")
STAGES.register(
    "curricula",
    Stage(
        "Curriculum zoo on MazeA/B, 50k env steps (issue 14)",
        (
            (
                "experiment=paper_baselines",
                "env=maze_a,maze_b",
                f"curriculum={ZOO}",
                "seed=0,1,2",
                "trainer.n_epochs=50",
            ),
        ),
        figures_every=16,
        notes=("VDS is `vds_light` (the released code's ensemble schedule); every curriculum on DDPG+HER.",),
    ),
)
STAGES.register(
    "mazes",
    Stage(
        "MazeA/B/C, 100k env steps, every curriculum (issue 17)",
        (
            (*MAZES, "curriculum=vds_light,uniform", "seed=0,1,2,3,4", "trainer.n_epochs=100"),
            (*MAZES, f"curriculum={GMM_TEACHERS}", "seed=0,1,2,3,4", "trainer.n_epochs=100"),
            (*MAZES, f"curriculum={OTHERS}", "seed=0,1,2", "trainer.n_epochs=100"),
        ),
        figures_every=33,
        notes=(
            "VDS is `vds_light`: a paper-preset (`vds`) maze run of 100k steps takes ~3.5-4 h on one core here "
            "(~55 CPU-hours for its 15 runs) against 26-81 min (median 38) for `vds_light`.",
        ),
    ),
)
STAGES.register(
    "fetch",
    Stage(
        "FetchPush and FetchPickAndPlace, 500k env steps (issue 17)",
        (
            ("experiment=paper_fetch", "env=fetch_push", "curriculum=vds_light,uniform", "seed=0,1,2,3,4", EPOCHS_500K),
            (
                "experiment=paper_fetch",
                "env=fetch_pick_and_place",
                "curriculum=vds_light,uniform",
                "seed=0,1,2",
                EPOCHS_500K,
            ),
        ),
        plot_args=("--smooth", "5"),
        notes=(VDS_LIGHT_ON_ROBOTICS,),
        final_eval_episodes=500,  # 20 episodes per epoch move in steps of 0.05: the final comparison wants more
    ),
)
# FetchPush with 8 envs: 25 cycles x 8 envs x 50 steps = 10k env steps per epoch, 25 epochs = 250k
PUSH_250K_8_ENVS = ("env=fetch_push", "env.num_envs=8", "trainer.n_cycles=25", "trainer.n_epochs=25")
BY_ALGO = "hydra.sweep.subdir='${env.name}/${hydra:runtime.choices.algo}_${hydra:runtime.choices.curriculum}/seed=${seed}'"  # quoted: its value holds '='
STAGES.register(
    "backbones",
    Stage(
        "Backbones and presets: FetchPush to 250k with the fast and mrl presets, SAC+HER on MazeA (issue 15)",
        (
            ("algo=ddpg_her_fast", *PUSH_250K_8_ENVS, "trainer.precision=auto", "seed=0,1,2", BY_ALGO),
            ("algo=ddpg_her_mrl", *PUSH_250K_8_ENVS, "trainer.precision=auto", "seed=0,1", BY_ALGO),
            (
                "algo=sac_her",
                "env=maze_a",
                "curriculum=vds_light,uniform",
                "seed=0,1,2",
                "trainer.n_epochs=30",
                BY_ALGO,
            ),
        ),
        notes=(
            "FetchPush presets with `trainer.precision=auto`: bf16 (the fastest mode with learning parity for HER, "
            "docs/results/speed) on CPUs with AMX or AVX512-BF16, fp32 elsewhere (emulated bf16 is ~10x slower); "
            "run folders are `runs/<env>/<algo>_<curriculum>/seed=<n>`.",
        ),
    ),
)
STAGES.register(
    "ant",
    Stage(
        "Ant U-maze: VDS+HER, HER and GoalGAN, 300k env steps (issue 16)",
        (("experiment=paper_ant", "env=ant_umaze", "curriculum=vds_light,uniform,goal_gan", "seed=0,1"),),
        plot_args=("--max-steps", "300000"),  # the VDS-light runs were extended past it (to 310k, stopped)
        figures_every=10,
        notes=("VDS is `vds_light`; T = 500, Baselines' updates per env step (conf/experiment/paper_ant.yaml).",),
    ),
)
# The paper's Hand panels (Figure 3: VDS+HER "clearly" above HER on HandManipulate*, SPEC section 5), two of
# its nine tasks. Each env's own budget: 50 epochs x 50 cycles x 2 envs x T 100 = 500k env steps. Measured
# on BlockRotateZ here (5 cycles, 2 cores shared with two other runs): 2.6 s per HER cycle, 4.5 s per VDS-light
# cycle, so ~1.9 h per HER run and ~3.2 h per VDS-light run, ~31 CPU-hours for the stage (less on idle cores).
STAGES.register(
    "hand",
    Stage(
        "HandManipulateBlockRotateZ and HandManipulateEggRotate, 500k env steps (paper Figure 3, Hand panels)",
        (
            (
                "experiment=paper_hand",
                "env=hand_manipulate_block_rotate_z,hand_manipulate_egg_rotate",
                "curriculum=vds_light,uniform",
                "seed=0,1,2",
            ),
        ),
        plot_args=("--smooth", "5"),
        notes=(VDS_LIGHT_ON_ROBOTICS,),
        final_eval_episodes=500,
    ),
)
