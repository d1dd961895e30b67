"""Config composition, the typed choices and the start-up validation (schema layer)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import typing
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.config import (
    AlgoConfig,
    Config,
    CurriculumConfig,
    Device,
    Disagreement,
    EnvConfig,
    HERConfig,
    SACConfig,
    TD3Config,
    TrainerConfig,
    VizConfig,
    compose_config,
    config_dir,
)
from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.curriculum.vds import DISAGREEMENT_FUNCTIONS
from vds_torchrl.envs.factory import make_env
from vds_torchrl.envs.registry import ENVS
from vds_torchrl.errors import ConfigError
from vds_torchrl.trainers import Trainer
from vds_torchrl.trainers.builders import relabel_probability, resolve_device
from vds_torchrl.validation import RULES, key_for_another_curriculum, validate_config

CONF = Path(config_dir())
ENV_CHOICES = sorted(p.stem for p in (CONF / "env").glob("*.yaml"))
ALGO_CHOICES = sorted(p.stem for p in (CONF / "algo").glob("*.yaml"))
CURRICULUM_CHOICES = sorted(p.stem for p in (CONF / "curriculum").glob("*.yaml"))
EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
REQUIRED = {
    "fetch_reach",
    "fetch_push",
    "fetch_pick_and_place",
    "fetch_slide",
    "hand_reach",
    "hand_manipulate_block",
    "hand_manipulate_block_rotate_parallel",
    "hand_manipulate_block_rotate_xyz",
    "hand_manipulate_block_rotate_z",
    "hand_manipulate_egg",
    "hand_manipulate_egg_rotate",
    "hand_manipulate_pen",
    "hand_manipulate_pen_rotate",
    "maze_a",
    "maze_b",
    "maze_c",
}


# ---------------------------------------------------------------------- composition
def test_env_choices_are_the_registry():
    assert REQUIRED <= set(ENV_CHOICES)
    assert set(ENV_CHOICES) == set(ENVS.names())


@pytest.mark.parametrize("env", ENV_CHOICES)
def test_every_env_choice_composes_and_validates(env):
    cfg = compose_config([f"env={env}"])
    validate_config(cfg)
    assert cfg.env.name == env and cfg.env.id == ENVS[env].id
    assert cfg.algo.polyak == 0.95 and cfg.algo.batch_size == 256 and cfg.algo.n_batches == 40
    assert cfg.env.max_episode_steps == ENVS[env].max_episode_steps
    if ENVS[env].group in ("fetch", "hand", "maze", "ant"):  # the paper's groups keep the paper's T
        # (Plappert et al. 2018 for Fetch/Hand; SPEC section 9 for the Ant mazes); a new group sets its own
        paper_t = 100 if env.startswith("hand_manipulate") else 500 if ENVS[env].group == "ant" else 50
        assert ENVS[env].max_episode_steps == paper_t
    assert (cfg.trainer.n_epochs, cfg.trainer.n_cycles) == (ENVS[env].n_epochs, ENVS[env].n_cycles)


@pytest.mark.parametrize("algo", ALGO_CHOICES)
@pytest.mark.parametrize("curriculum", CURRICULUM_CHOICES)
@pytest.mark.parametrize("debug", [[], ["debug=smoke"]])
def test_every_preset_is_valid(algo, curriculum, debug):
    validate_config(compose_config([f"algo={algo}", f"curriculum={curriculum}", *debug]))


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_is_valid(experiment):
    validate_config(compose_config([f"experiment={experiment}"]))


def test_paper_defaults():
    cfg = compose_config([])
    a = cfg.algo
    assert (a.hidden, a.layers, a.lr_actor, a.lr_critic, a.buffer_size) == (256, 3, 1e-3, 1e-3, 1_000_000)
    assert (a.action_l2, a.clip_return, a.her.replay_k) == (1.0, True, 4)
    assert (a.exploration.random_eps, a.exploration.noise_eps) == (0.3, 0.2)
    assert (a.normalizer.eps, a.normalizer.clip, a.normalizer.clip_obs) == (0.01, 5.0, 200.0)
    assert cfg.env.n_cycles == 10 and cfg.env.num_envs == 2 and cfg.trainer.n_test_rollouts == 10
    assert cfg.device is Device.auto
    assert relabel_probability(a.her) == pytest.approx(0.8)
    assert relabel_probability(compose_config(["algo.her.replay_k=0"]).algo.her) == 0.0
    assert relabel_probability(compose_config(["algo=ddpg"]).algo.her) == 0.0


# ---------------------------------------------------------------------- Hydra's own refusals
@pytest.mark.parametrize(
    "override",
    [
        "algo.batch_sise=3",
        "algo.batch_size=abc",
        "env=fetch_reech",
        "trainer.n_epochs=1.5",
        "curriculum=foo",
        "curriculum.disagreement=foo",
        "device=gpu",
    ],
)
def test_wrong_keys_types_and_choices_fail_at_compose(override):
    with pytest.raises((HydraException, OmegaConfBaseException)):
        compose_config([override])


# ---------------------------------------------------------------------- validate_config
BAD = [
    # (overrides, the key the error names)
    (["algo.batch_size=-5"], "algo.batch_size"),
    (["algo.batch_size=2000000"], "algo.batch_size"),
    (["debug=smoke", "algo.batch_size=20000"], "algo.batch_size"),
    (["env.num_envs=0"], "env.num_envs"),
    (["env.max_episode_steps=0"], "env.max_episode_steps"),
    (["env.n_cycles=0"], "env.n_cycles"),
    (["env.n_epochs=0"], "env.n_epochs"),
    (["env.id=FetchFoo-v1"], "env.id"),
    (["seed=-1"], "seed"),
    (["algo.name=ppo"], "algo.name"),
    (["algo.name=td3"], "algo.name"),  # a registered name on the DDPG preset: TD3's keys are missing
    (["algo=td3_her", "algo.policy_noise=-0.1"], "algo.policy_noise"),
    (["algo=td3_her", "algo.noise_clip=-1"], "algo.noise_clip"),
    (["algo=td3_her", "algo.policy_delay=0"], "algo.policy_delay"),
    (["algo=sac_her", "algo.alpha_init=0"], "algo.alpha_init"),
    (["algo=sac_her", "algo.target_entropy=nan"], "algo.target_entropy"),
    (["algo=sac_her", "algo.lr_alpha=0"], "algo.lr_alpha"),
    (["algo.hidden=0"], "algo.hidden"),
    (["algo.layers=0"], "algo.layers"),
    (["algo.lr_actor=0"], "algo.lr_actor"),
    (["algo.lr_critic=-1e-3"], "algo.lr_critic"),
    (["algo.lr_actor=nan"], "algo.lr_actor"),
    (["algo.polyak=1.5"], "algo.polyak"),
    (["algo.polyak=1"], "algo.polyak"),
    (["algo.polyak=0"], "algo.polyak"),
    (["algo.gamma=1"], "algo.gamma"),
    (["algo.gamma=0"], "algo.gamma"),
    (["algo.action_l2=-1"], "algo.action_l2"),
    (["algo.buffer_size=0"], "algo.buffer_size"),
    (["algo.replay_memory_budget_gb=-1"], "algo.replay_memory_budget_gb"),
    (["algo.n_batches=0"], "algo.n_batches"),
    (["algo.her.replay_k=-1"], "algo.her.replay_k"),
    (["algo.her.replay_k=-0.5"], "algo.her.replay_k"),
    (["algo.normalizer.eps=0"], "algo.normalizer.eps"),
    (["algo.normalizer.clip=0"], "algo.normalizer.clip"),
    (["algo.normalizer.clip_obs=-1"], "algo.normalizer.clip_obs"),
    (["algo.exploration.random_eps=1.1"], "algo.exploration.random_eps"),
    (["algo.exploration.noise_eps=-0.1"], "algo.exploration.noise_eps"),
    (["curriculum.method=foo"], "curriculum.method"),
    (["curriculum=vds", "curriculum.ensemble_size=1"], "curriculum.ensemble_size"),
    (["curriculum=vds", "curriculum.n_candidates=0"], "curriculum.n_candidates"),
    (["curriculum=vds_light", "curriculum.ensemble_batch_size=0"], "curriculum.ensemble_batch_size"),
    (["curriculum=vds", "curriculum.ensemble_n_batches=-1"], "curriculum.ensemble_n_batches"),
    (["curriculum=vds", "curriculum.ensemble_lr=0"], "curriculum.ensemble_lr"),
    (["trainer.n_epochs=0"], "trainer.n_epochs"),
    (["trainer.n_cycles=0"], "trainer.n_cycles"),
    (["trainer.n_test_rollouts=0"], "trainer.n_test_rollouts"),
    (["trainer.checkpoint_every=-1"], "trainer.checkpoint_every"),
    (["trainer.num_threads=0"], "trainer.num_threads"),
    (["viz.every=-1"], "viz.every"),
    (["viz.grid=1"], "viz.grid"),
]


@pytest.mark.parametrize(("overrides", "key"), BAD, ids=[" ".join(o) for o, _ in BAD])
def test_validate_config_refuses(overrides, key):
    with pytest.raises(ConfigError) as err:
        validate_config(compose_config(overrides))
    message = str(err.value)
    assert message.startswith(f"{key}=") and ": set " in message and "\n" not in message


def test_validate_config_messages():
    def message(overrides):
        with pytest.raises(ConfigError) as err:
            validate_config(compose_config(overrides))
        return str(err.value)

    assert message(["algo.polyak=1.5"]) == "algo.polyak=1.5: set 0 < algo.polyak < 1 (Baselines: 0.95)"
    assert message(["trainer.n_epochs=0"]).startswith("trainer.n_epochs=0: set trainer.n_epochs >= 1")
    assert "algo.buffer_size=10000" in message(["debug=smoke", "algo.batch_size=20000"])
    assert "one of ddpg" in message(["algo.name=ppo"])
    assert "algo=<a preset of td3>" in message(["algo.name=td3"])


def test_ensemble_rules_only_apply_to_vds():
    validate_config(compose_config(["curriculum=uniform", "curriculum.ensemble_size=1"]))


@pytest.mark.parametrize("override", ["+trainer.n_epoch=5", "+algo.policy_noise=0.1", "+foo=1", "+algo.her.k=4"])
def test_plus_added_keys_outside_the_schema_are_refused(override):
    """Hydra's ``+key=`` (which its own error for a typo recommends) adds a key past the struct schema."""
    key = override.removeprefix("+").split("=")[0]
    with pytest.raises(ConfigError, match=rf"^{key}: no such key"):
        validate_config(compose_config([override]))


def test_curriculum_keys_another_curriculum_reads_get_a_note():
    """Only keys set on the command line: presets such as debug=smoke shrink every curriculum's keys."""
    assert key_for_another_curriculum(compose_config(["debug=smoke"]), overridden=set()) is None
    note = key_for_another_curriculum(
        compose_config(["curriculum=uniform", "curriculum.ensemble_size=7"]), {"curriculum.ensemble_size"}
    )
    assert note == "curriculum.ensemble_size=7 is ignored: curriculum uniform does not use it (read by: vds)"
    for curriculum, key in [("vds", "curriculum.ensemble_size=7"), ("covar_gmm", "curriculum.absolute_lp=true")]:
        cfg = compose_config([f"curriculum={curriculum}", key])
        assert key_for_another_curriculum(cfg, {key.split("=")[0]}) is None


def test_every_curriculum_key_says_which_curricula_read_it():
    """So that the note above covers every method-specific key, a new one included."""
    readers = {rule.key for rule in RULES if rule.key.startswith("curriculum.") and hasattr(rule.when, "names")}
    fields = {f"curriculum.{f.name}" for f in dataclasses.fields(CurriculumConfig)} - {
        "curriculum.name",
        "curriculum.method",
    }
    assert fields <= readers, sorted(fields - readers)


def test_trainer_validates_before_building(tmp_path):
    with pytest.raises(ConfigError, match=r"^trainer\.n_epochs=0: "):
        Trainer(compose_config(["debug=smoke", "trainer.n_epochs=0"]), tmp_path)
    assert not any(tmp_path.iterdir())


def test_semantic_errors_outside_the_schema():
    with pytest.raises(ConfigError, match="set env.workers=false"):
        make_env("vds_torchrl/MazeA-v0", num_envs=1, workers=True)


def _numeric_keys(schema: type, prefix: str = "") -> set[str]:
    """Dotted keys of the int/float (optionally null) fields of a schema, recursively."""
    keys, hints = set(), typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        kind, args = hints[f.name], set(typing.get_args(hints[f.name])) - {type(None)}
        if dataclasses.is_dataclass(kind):
            keys |= _numeric_keys(kind, f"{prefix}{f.name}.")
        elif kind in (int, float) or (args and args <= {int, float}):
            keys.add(f"{prefix}{f.name}")
    return keys


def test_every_numeric_and_registry_field_has_a_rule():
    expected = {"env.id", "algo.name", "curriculum.method"}
    expected |= {k for k in _numeric_keys(Config) if not k.startswith("logger.")}  # logger: its own checks
    for _, spec in ALGORITHMS.items():
        expected |= _numeric_keys(spec.schema, "algo.")
    for _, spec in CURRICULA.items():
        expected |= _numeric_keys(spec.schema, "curriculum.")
    assert {"algo.her.replay_k", "algo.gamma", "seed", "trainer.num_threads", "viz.grid"} <= expected
    assert expected <= {rule.key for rule in RULES}


# ---------------------------------------------------------------------- enums
def test_disagreement_enum_is_the_supported_set():
    assert {d.value for d in Disagreement} == set(DISAGREEMENT_FUNCTIONS)
    cfg = compose_config(["curriculum=vds", "curriculum.disagreement=tanh"])
    assert cfg.curriculum.disagreement is Disagreement.tanh
    assert DISAGREEMENT_FUNCTIONS[cfg.curriculum.disagreement] is DISAGREEMENT_FUNCTIONS["tanh"]
    assert str(cfg.curriculum.disagreement) == f"{cfg.curriculum.disagreement}" == "tanh"


def test_enum_interpolations_are_plain_values():
    cfg = compose_config(["experiment=ablation_f", "curriculum.disagreement=exp"])
    assert cfg.logger.group == "fetch_push-vds-f_exp"


def test_device_enum_is_resolvable():
    import torch

    assert {d.value for d in Device} == {"auto", "cpu", "cuda"}
    assert resolve_device(Device.cpu).type == "cpu" and resolve_device("cpu").type == "cpu"
    assert resolve_device(Device.auto).type in ("cpu", "cuda")
    assert resolve_device(compose_config(["device=cpu"]).device).type == "cpu"
    if torch.cuda.is_available():
        assert resolve_device(Device.cuda).type == "cuda"
    else:
        with pytest.raises(ConfigError, match="device=cuda: CUDA is not available"):
            resolve_device(Device.cuda)


def test_schema_fields_and_conf_defaults_are_commented():
    source = Path(sys.modules[Config.__module__].__file__).read_text().splitlines()
    schemas = (Config, EnvConfig, AlgoConfig, TD3Config, SACConfig, HERConfig, CurriculumConfig, TrainerConfig)
    for schema in (*schemas, VizConfig):
        for f in dataclasses.fields(schema):
            lines = [line for line in source if line.startswith(f"    {f.name}: ")]
            assert lines and all("#" in line for line in lines), f"{schema.__name__}.{f.name} has no comment"
    for group in ["algo", "curriculum", "debug", "trainer", "viz", "."]:
        for path in (CONF / group).glob("*.yaml"):
            for line in path.read_text().splitlines():
                body = line.strip()
                if body and not body.startswith("#") and not body.endswith(":") and "# @package" not in body:
                    if body.startswith("- _self_") or body.startswith("dir:") or body.startswith("subdir:"):
                        continue
                    assert "#" in line, f"{path.name}: {line!r} has no comment"


# ---------------------------------------------------------------------- the real vds-train
VDS_TRAIN = Path(sys.executable).parent / "vds-train"
CLI_BAD = [
    ("algo.batch_size=-5", "algo.batch_size"),
    ("env.num_envs=0", "env.num_envs"),
    ("algo.hidden=0", "algo.hidden"),
    ("algo.polyak=1.5", "algo.polyak"),
    ("algo.her.replay_k=-1", "algo.her.replay_k"),
    ("trainer.n_epochs=0", "trainer.n_epochs"),
    ("env.max_episode_steps=0", "env.max_episode_steps"),
    ("algo.layers=0", "algo.layers"),
    ("curriculum=vds curriculum.ensemble_size=1", "curriculum.ensemble_size"),
    ("algo.batch_size=2000000", "algo.batch_size"),
    ("--cfg job algo.polyak=1.5", "algo.polyak"),  # printing a config checks it as a start does
]
CLI_HYDRA = [
    ("device=gpu", "Invalid value 'gpu'"),
    ("curriculum.disagreement=foo", "Invalid value 'foo'"),
    ("algo.policy_noise=0.1", "algo.policy_noise: not a key"),  # TD3's option on DDPG
    ("curriculum=foo", "curriculum=foo: unknown choice; choose one of alp_gmm"),
    ("algo.batch_size=abc", "algo.batch_size=abc: Value 'abc'"),
    ("+trainer.n_epoch=5", "trainer.n_epoch: no such key"),  # + adds a key past the schema
]


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Every bad ``vds-train`` command line, run side by side (each is mostly interpreter start-up)."""
    env = {**os.environ, "RL_WARNINGS": "0", "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    lines = [o for o, _ in CLI_BAD + CLI_HYDRA]

    def run(line: str) -> subprocess.CompletedProcess:
        run_dir = tmp_path_factory.mktemp("run")
        argv = [str(VDS_TRAIN), *line.split(), f"hydra.run.dir={run_dir}"]
        return subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        return dict(zip(lines, pool.map(run, lines)))


@pytest.mark.parametrize(("line", "key"), CLI_BAD)
def test_vds_train_refuses_bad_values_in_one_line(cli_runs, line, key):
    run = cli_runs[line]
    assert run.returncode != 0
    assert "Traceback" not in run.stderr + run.stdout
    errors = [x for x in run.stderr.splitlines() if x.startswith("vds-train: error:")]
    assert len(errors) == 1 and errors[0].startswith(f"vds-train: error: {key}="), run.stderr
    assert "run folder" not in run.stdout  # refused before anything was built


@pytest.mark.parametrize(("line", "message"), CLI_HYDRA)
def test_vds_train_hydra_errors_have_no_traceback(cli_runs, line, message):
    run = cli_runs[line]
    assert run.returncode != 0
    assert "Traceback" not in run.stderr + run.stdout
    assert message in run.stderr and "run folder" not in run.stdout
    lines = [x for x in run.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("vds-train: error: "), run.stderr  # one line, with the fix
