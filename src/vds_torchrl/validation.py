"""Checks of a composed run config that its types cannot express (ranges, cross-field rules).

Hydra and the schemas of :mod:`vds_torchrl.config` already refuse unknown keys, wrong types and
unknown enum choices; :func:`validate_config` checks the rest once, at start, before any env or
network is built: keys that Hydra's ``+key=`` let past the schema, and the rules. The rules are
one table, :data:`RULES`: a key, a check and a hint, so a failure is always the one line
``<key>=<value>: set <rule> (<hint>)``. :func:`key_for_another_curriculum` notes a ``curriculum.*``
value that the chosen curriculum ignores.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from vds_torchrl.errors import ConfigError

__all__ = ["RULES", "Check", "Rule", "validate_config"]


@dataclass(frozen=True)
class Check:
    """``ok(value, cfg)`` holds for a valid value; ``rule(key, cfg)`` says what to set instead."""

    ok: Callable[[Any, DictConfig], bool]
    rule: Callable[[str, DictConfig], str]


@dataclass(frozen=True)
class Rule:
    key: str  # dotted config key
    check: Check
    hint: str = ""  # the usual value, in parentheses after the rule
    when: Callable[[DictConfig], bool] | None = None  # only for configs that use the key


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def at_least(low: int | float, infinite_ok: bool = False) -> Check:
    """``v >= low``; ``infinite_ok`` also takes ``+inf`` (a limit that the formula using it reaches)."""
    return Check(
        lambda v, _: (_number(v) or (infinite_ok and v == math.inf)) and v >= low,
        lambda key, _: f"{key} >= {low}" + (" (inf allowed)" if infinite_ok else ""),
    )


def positive() -> Check:
    return Check(lambda v, _: _number(v) and v > 0, lambda key, _: f"{key} > 0")


def within(low: float, high: float, closed: bool) -> Check:
    """``low <= v <= high`` (``closed``) or ``low < v < high``."""
    if closed:
        return Check(lambda v, _: _number(v) and low <= v <= high, lambda key, _: f"{low} <= {key} <= {high}")
    return Check(lambda v, _: _number(v) and low < v < high, lambda key, _: f"{low} < {key} < {high}")


def optional(check: Check) -> Check:
    """``check``, or null."""
    return Check(lambda v, cfg: v is None or check.ok(v, cfg), lambda key, cfg: f"{check.rule(key, cfg)} or null")


def at_most_key(other: str) -> Check:
    """``v <= cfg.<other>``."""
    return Check(
        lambda v, cfg: _number(v) and v <= OmegaConf.select(cfg, other),
        lambda key, cfg: f"{key} <= {other}={OmegaConf.select(cfg, other)}",
    )


def at_least_key(other: str) -> Check:
    """``v >= cfg.<other>``."""
    return Check(
        lambda v, cfg: _number(v) and v >= OmegaConf.select(cfg, other),
        lambda key, cfg: f"{key} >= {other}={OmegaConf.select(cfg, other)}",
    )


def finite() -> Check:
    return Check(lambda v, _: _number(v), lambda key, _: f"{key} to a finite number")


def registered(names: Callable[[], list[str]]) -> Check:
    """A name of a component registry (looked up when checked, so late registrations count)."""
    return Check(lambda v, _: v in names(), lambda key, _: f"{key} to one of {', '.join(names())}")


def _algorithms() -> list[str]:
    from vds_torchrl.algorithms import ALGORITHMS

    return ALGORITHMS.names()


def _algo_schema_fits() -> Check:
    """``algo.*`` has every field of the named algorithm's schema (``algo.name=td3`` on the DDPG preset has not)."""

    def ok(name: Any, cfg: DictConfig) -> bool:
        from vds_torchrl.algorithms import ALGORITHMS

        if name not in ALGORITHMS.names():
            return True  # the registry rule reports it
        return {f.name for f in dataclasses.fields(ALGORITHMS[name].schema)} <= set(cfg.algo.keys())

    return Check(ok, lambda key, cfg: f"algo=<a preset of {OmegaConf.select(cfg, key)}> instead of {key}")


def _curricula() -> list[str]:
    from vds_torchrl.curriculum import CURRICULA

    return CURRICULA.names()


def _env_ids() -> list[str]:
    from vds_torchrl.envs.registry import ENVS

    return [spec.id for _, spec in ENVS.items()]


@dataclass(frozen=True)
class _Method:
    """``when``: the curriculum is one of ``names`` (its keys matter); the rules with one say which
    curricula read a ``curriculum.*`` key (:func:`key_for_another_curriculum`)."""

    names: tuple[str, ...]

    def __call__(self, cfg: DictConfig) -> bool:
        return cfg.curriculum.method in self.names


def _method(*names: str) -> _Method:
    return _Method(names)


#: the check of a key whose values its type already limits: its rule only says which curricula read it
_TYPED = Check(lambda v, _: True, lambda k, _: k)
_vds = _method("vds")  # the curriculum trains a value ensemble (the curriculum.ensemble_* keys matter)
_GMM, _BOX, _KDE = _method("alp_gmm", "covar_gmm"), _method("alp_gmm", "covar_gmm", "riac"), _method("mega", "omega")
_GAN, _OMEGA = _method("goal_gan"), _method("omega")


def _algo(*names: str) -> Callable[[DictConfig], bool]:
    """The algorithm is one of ``names`` (its own ``algo.*`` keys matter)."""
    return lambda cfg: cfg.algo.name in names


_TD3, _SAC = _algo("td3"), _algo("sac")


def ddpg_only(default: Any) -> Check:
    """``v == default`` unless ``algo.name`` is ddpg (the knob is implemented by the DDPG agent only)."""
    return Check(
        lambda v, cfg: cfg.algo.name == "ddpg" or v == default,
        lambda key, cfg: f"{key}={show(default)} for algo.name={cfg.algo.name} (DDPG only)",
    )


def _above_key(other: str) -> Check:
    return Check(
        lambda v, cfg: _number(v) and v > OmegaConf.select(cfg, other),
        lambda key, cfg: f"{key} > {other}={OmegaConf.select(cfg, other)}",
    )


def _NO_NESTED_WORKERS(key: str, cfg: DictConfig) -> str:  # noqa: N802 - a Check's rule, named as a constant
    return f"{key}=false with trainer.overlap=true (its collector process steps the envs), or trainer.overlap=false"


#: every numeric and registry-choice field of the schemas, in the order a config is read
RULES: tuple[Rule, ...] = (
    Rule("seed", at_least(0), "gymnasium seeds are non-negative"),
    Rule("env.id", registered(_env_ids), "choose the task with env=<name> instead"),
    Rule("env.num_envs", at_least(1), "default: 2"),
    Rule("env.max_episode_steps", at_least(1), "the task's T: 50, 100 for hand_manipulate_*"),
    Rule("env.n_cycles", at_least(1), "Baselines: 50, 10 for FetchReach and the mazes"),
    Rule("env.n_epochs", at_least(1), "the task's default: 50, 5 for FetchReach"),
    Rule("algo.name", registered(_algorithms), "default: ddpg"),
    Rule("algo.name", _algo_schema_fits(), "e.g. algo=td3_her: algo.* lacks the algorithm's own keys"),
    Rule("algo.hidden", at_least(1), "Baselines: 256"),
    Rule("algo.layers", at_least(1), "Baselines: 3"),
    Rule("algo.lr_actor", positive(), "Baselines: 1e-3"),
    Rule("algo.lr_critic", positive(), "Baselines: 1e-3"),
    Rule("algo.polyak", within(0, 1, closed=False), "Baselines: 0.95"),
    Rule("algo.gamma", optional(within(0, 1, closed=False)), "null: 1 - 1/T"),
    Rule("algo.action_l2", at_least(0), "Baselines: 1.0"),
    Rule("algo.buffer_size", at_least(1), "Baselines: 1000000"),
    Rule("algo.replay_memory_budget_gb", at_least(0), "default: 8.0"),
    Rule("algo.batch_size", at_least(1), "Baselines: 256"),
    Rule("algo.batch_size", at_most_key("algo.buffer_size"), "Baselines: 256"),
    Rule("algo.n_batches", at_least(1), "Baselines: 40"),
    Rule("algo.layer_norm", ddpg_only(False), "mrl preset: true"),
    Rule("algo.activation", ddpg_only("relu"), "Baselines: relu; mrl preset: gelu"),
    Rule("algo.init", ddpg_only("xavier"), "Baselines: xavier; mrl preset: orthogonal"),
    Rule("algo.target_update_every", at_least(0), "0: once per cycle; mrl: 10"),
    Rule("algo.target_update_every", ddpg_only(0), "0: once per cycle; mrl: 10"),
    Rule("algo.warmup_steps", at_least(0), "0: none; mrl: 5000"),
    Rule("algo.random_steps", at_least(0), "0: none; mrl: 10000"),
    # inf: every transition relabelled (what checkpoints written with relabel_probability: 1.0 meant)
    Rule(
        "algo.her.replay_k", at_least(0, infinite_ok=True), "relabel probability 1 - 1/(1 + k) in [0, 1]; Baselines: 4"
    ),
    Rule("algo.her.actual_k", at_least(0), "0: future only; mrl futureactual_2_2: replay_k=2, actual_k=2"),
    Rule("algo.her.future_warm_up", at_least(0), "0: none; mrl: 25000"),
    Rule("algo.normalizer.eps", positive(), "Baselines: 0.01"),
    Rule("algo.normalizer.clip", positive(), "Baselines: 5.0"),
    Rule("algo.normalizer.clip_obs", positive(), "Baselines: 200.0"),
    Rule("algo.exploration.random_eps", within(0, 1, closed=True), "Baselines: 0.3"),
    Rule("algo.exploration.noise_eps", within(0, 1, closed=True), "Baselines: 0.2"),
    Rule("algo.policy_noise", at_least(0), "Fujimoto: 0.2", when=_TD3),
    Rule("algo.noise_clip", at_least(0), "Fujimoto: 0.5", when=_TD3),
    Rule("algo.policy_delay", at_least(1), "Fujimoto: 2", when=_TD3),
    Rule("algo.alpha_init", positive(), "sac_her: 0.1; torchrl: 1.0", when=_SAC),
    Rule("algo.target_entropy", optional(finite()), "null: -action_dim", when=_SAC),
    Rule("algo.lr_alpha", positive(), "default: 1e-3", when=_SAC),
    Rule(
        "curriculum.method",
        registered(_curricula),
        "or pick a preset: curriculum=<name> of conf/curriculum/, e.g. vds_light",
    ),
    Rule("curriculum.ensemble_size", at_least(2), "one member cannot disagree; paper: 3", when=_vds),
    Rule("curriculum.n_candidates", at_least(1), "paper: 1000", when=_vds),
    Rule("curriculum.ensemble_batch_size", at_least(1), "paper: 1000, vds_light: 256", when=_vds),
    Rule("curriculum.ensemble_n_batches", at_least(0), "paper: 100, vds_light: 40", when=_vds),
    Rule("curriculum.ensemble_lr", positive(), "paper: 1e-3", when=_vds),
    Rule("curriculum.disagreement", _TYPED, when=_vds),  # an enum
    Rule("curriculum.absolute_lp", _TYPED, when=_method("covar_gmm")),  # a bool
    Rule("curriculum.n_candidates", at_least(1), "mega: 500", when=_KDE),
    Rule("curriculum.random_ratio", within(0, 1, closed=True), "ALP-GMM authors: 0.2", when=_BOX),
    Rule("curriculum.bootstrap_episodes", at_least(0), "ALP-GMM authors: 250", when=_GMM),
    Rule("curriculum.fit_every", at_least(1), "ALP-GMM authors: 250", when=_GMM),
    Rule("curriculum.fit_window", at_least(2), "ALP-GMM authors: 250", when=_GMM),
    Rule("curriculum.gmm_min_components", at_least(1), "ALP-GMM authors: 2", when=_GMM),
    Rule(
        "curriculum.gmm_max_components", at_least_key("curriculum.gmm_min_components"), "ALP-GMM authors: 10", when=_GMM
    ),
    Rule("curriculum.region_max_points", at_least(4), "RIAC: 200", when=_method("riac")),
    Rule("curriculum.region_split_attempts", at_least(1), "RIAC: 50", when=_method("riac")),
    Rule("curriculum.region_min_fraction", within(0, 0.5, closed=False), "RIAC: 1/6", when=_method("riac")),
    Rule("curriculum.goid_low", within(0, 1, closed=True), "GoalGAN: 0.1", when=_GAN),
    Rule("curriculum.goid_high", _above_key("curriculum.goid_low"), "GoalGAN: 0.9", when=_GAN),
    Rule("curriculum.goid_high", within(0, 1, closed=True), "GoalGAN: 0.9", when=_GAN),
    Rule("curriculum.gan_rollouts_per_goal", at_least(1), "GoalGAN: 2", when=_GAN),
    Rule("curriculum.gan_p_old", within(0, 1, closed=True), "GoalGAN: 0.2", when=_GAN),
    Rule("curriculum.gan_goal_noise", at_least(0), "default: 0.05", when=_GAN),
    Rule("curriculum.gan_update_size", at_least(1), "default: 100", when=_GAN),
    Rule("curriculum.gan_iterations", at_least(1), "default: 200", when=_GAN),
    Rule("curriculum.gan_noise_dim", at_least(1), "GoalGAN: 4", when=_GAN),
    Rule("curriculum.gan_hidden", at_least(1), "default: 256", when=_GAN),
    Rule("curriculum.gan_lr", positive(), "default: 1e-3", when=_GAN),
    Rule("curriculum.kde_bandwidth", positive(), "mrl: 0.1", when=_KDE),
    Rule("curriculum.kde_refit_every", at_least(1), "default: 10 cycles", when=_KDE),
    Rule("curriculum.kde_samples", at_least(2), "mrl: 10000", when=_KDE),
    Rule("curriculum.cutoff_init", finite(), "mrl: -3", when=_KDE),
    Rule("curriculum.cutoff_step", at_least(0), "mrl: 1", when=_KDE),
    Rule("curriculum.cutoff_success_low", within(0, 1, closed=True), "mrl: 0.3", when=_KDE),
    Rule("curriculum.cutoff_success_high", _above_key("curriculum.cutoff_success_low"), "mrl: 0.7", when=_KDE),
    Rule("curriculum.omega_bias", finite(), "mrl: -3", when=_OMEGA),
    Rule("curriculum.omega_dg_samples", at_least(2), "mrl: 1000", when=_OMEGA),
    Rule("trainer.n_epochs", at_least(1), "default: env.n_epochs"),
    Rule("trainer.n_cycles", at_least(1), "default: env.n_cycles"),
    Rule("trainer.n_test_rollouts", at_least(1), "default: 10"),
    Rule("trainer.checkpoint_every", at_least(0), "0: only at the end; default: 1"),
    Rule("trainer.num_threads", optional(at_least(1)), "null: torch's default"),
    Rule("env.workers", Check(lambda v, cfg: not (v and cfg.trainer.overlap), _NO_NESTED_WORKERS), "default: false"),
    Rule("viz.every", at_least(0), "0: off"),
    Rule("viz.grid", at_least(2), "default: 41"),
)


def show(value: Any) -> str:
    """A value as it is written in an override: ``null``, ``true``, ``identity``, ``1.5``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, Enum):
        return str(value.value)
    return str(value)


def unknown_keys(node: DictConfig, path: str = "") -> list[str]:
    """Keys of ``node`` and its sub-configs that their schema dataclass lacks (added with ``+key=``)."""
    schema, out = OmegaConf.get_type(node), []
    if dataclasses.is_dataclass(schema):
        fields = {f.name for f in dataclasses.fields(schema)}
        out += [f"{path}{k}" for k in node.keys() if k not in fields]
    for key in node.keys():
        child = node._get_node(key)
        if isinstance(child, DictConfig) and f"{path}{key}" not in out:
            out += unknown_keys(child, f"{path}{key}.")
    return out


def key_for_another_curriculum(
    cfg: DictConfig, overridden: set[str] | None = None, rules: tuple[Rule, ...] = RULES
) -> str | None:
    """A note on the first ``curriculum.*`` key set away from its schema default that only other curricula
    read (None if there is none), among ``overridden`` keys if given (the command line's: presets such as
    ``debug=smoke`` shrink every curriculum's keys). A note, not an error: a sweep over curricula shares them."""
    from vds_torchrl.config import CurriculumConfig

    readers: dict[str, set[str]] = {}
    for rule in rules:
        if rule.key.startswith("curriculum.") and isinstance(rule.when, _Method):
            readers.setdefault(rule.key, set()).update(rule.when.names)
    defaults = {f.name: f.default for f in dataclasses.fields(CurriculumConfig)}
    method = cfg.curriculum.method
    for key, names in readers.items():
        field = key.removeprefix("curriculum.")
        if overridden is not None and key not in overridden:
            continue
        if method not in names and OmegaConf.select(cfg, key) != defaults[field]:
            return (
                f"{key}={show(OmegaConf.select(cfg, key))} is ignored: curriculum {method} does not use it "
                f"(read by: {', '.join(sorted(names))})"
            )
    return None


def validate_config(cfg: DictConfig, rules: tuple[Rule, ...] = RULES) -> None:
    """Raise :class:`~vds_torchrl.errors.ConfigError` with ``<key>=<value>: <fix>`` for the first bad setting."""
    if extra := unknown_keys(cfg):
        raise ConfigError(
            f"{extra[0]}: no such key (a + override adds it unchecked); check its spelling: "
            "vds-train --cfg job lists every key"
        )
    for rule in rules:
        try:
            if rule.when is not None and not rule.when(cfg):
                continue
            value = OmegaConf.select(cfg, rule.key, throw_on_missing=True)
        except OmegaConfBaseException as err:  # a missing (???) value or a broken interpolation
            raise ConfigError(f"{rule.key}=???: set {rule.key} ({str(err).splitlines()[0]})") from None
        if not rule.check.ok(value, cfg):
            hint = f" ({rule.hint})" if rule.hint else ""
            raise ConfigError(f"{rule.key}={show(value)}: set {rule.check.rule(rule.key, cfg)}{hint}")
