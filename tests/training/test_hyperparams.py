"""Training-config lint: the shipped YAML files parse, every key is reserved or accepted by the
algorithm, every entry builds a model, and bad configs fail with errors naming the key."""

from __future__ import annotations

import re
from pathlib import Path

import aifm
import pytest
from aifm import ConfigError
from aifm.runs import algo_class, read_yaml
from aifm.training.hyperparams import (
    RESERVED_KEYS,
    build_model_kwargs,
    build_policy,
    config_dir,
    lint_file,
    load_hyperparams,
)

ALL_SHIPPED = sorted(config_dir().glob("*.yml"))
SHIPPED = [p for p in ALL_SHIPPED if not p.stem.startswith("rllib_")]  # SB3 (RLlib: test_ray)


def test_shipped_configs_exist() -> None:
    names = {p.stem for p in SHIPPED}
    assert {"ppo", "sac"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_config_lints(path: Path) -> None:
    keys = lint_file(path)
    assert "default" in keys
    for env_id in aifm.ENV_IDS.values():
        hp = load_hyperparams(path.stem, env_id, path)
        assert hp.n_envs >= 1 and hp.n_timesteps > 0


@pytest.mark.parametrize("path", ALL_SHIPPED, ids=lambda p: p.name)
def test_every_env_entry_has_a_provenance_comment(path: Path) -> None:
    """Each env entry is preceded by a comment saying what it reached and how (or that it is
    untuned)."""
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^(AIFM/[A-Za-z]+-v\d+):", line)
        if not m:
            continue
        j = i - 1
        comments = []
        while j >= 0 and lines[j].startswith("#"):
            comments.append(lines[j])
            j -= 1
        text = " ".join(comments).lower()
        assert comments, f"{path.name}: {m.group(1)} has no provenance comment above it"
        assert "tuned" in text or "untuned" in text, f"{path.name}: {m.group(1)}: {comments}"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_entry_builds_a_model(path: Path) -> None:
    from aifm.sb3 import AifmVecEnv

    algo = path.stem
    cls = algo_class(algo)
    for env_id in aifm.ENV_IDS.values():
        hp = load_hyperparams(algo, env_id, path, {"buffer_size": 1000} if algo != "ppo" else {})
        venv = AifmVecEnv(env_id, n_envs=hp.n_envs, env_kwargs=hp.env_kwargs)
        model = cls(build_policy(hp), venv, device="cpu", **build_model_kwargs(hp))
        assert model.policy is not None


def _write(tmp_path: Path, text: str, name: str = "ppo.yml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_unknown_key_is_rejected_with_a_suggestion(tmp_path: Path) -> None:
    p = _write(tmp_path, "default:\n  learning_rat: 0.001\n")
    with pytest.raises(ConfigError, match=r"learning_rat.*did you mean 'learning_rate'"):
        lint_file(p)


def test_key_of_another_algorithm_is_rejected(tmp_path: Path) -> None:
    p = _write(tmp_path, "AIFM/Heading-v0:\n  clip_range: 0.2\n", "sac.yml")
    with pytest.raises(ConfigError, match=r"clip_range.*not .*accepted by SAC"):
        lint_file(p)


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ("  env_kwargs:\n    max_episode_step: 10\n", "max_episode_step"),
        ("  learning_rate: exp_3e-4\n", "schedule"),
        ("  learning_rate: lin_abc\n", "lin_"),
        ("  gamma: lin_0.99\n", "schedules are supported"),
        ("  policy_kwargs:\n    net_arc: [64]\n", "net_arc"),
        ("  policy_kwargs:\n    activation_fn: sigmoidal\n", "activation_fn"),
        ("  normalize:\n    norm_ob: true\n", "norm_ob"),
        ("  n_envs: 0\n", "n_envs"),
        ("  n_timesteps: lots\n", "n_timesteps"),
        ("  policy: TransformerPolicy\n", "TransformerPolicy"),
        ("  noise_std: 0.1\n", "noise"),
        ("  seed: -1\n", "seed"),
        ("  env: foo\n", "set by the trainer"),
    ],
)
def test_bad_entries_name_the_problem(tmp_path: Path, entry: str, match: str) -> None:
    p = _write(tmp_path, "AIFM/Heading-v0:\n" + entry)
    with pytest.raises(ConfigError, match=match):
        lint_file(p)


def test_unknown_top_level_key_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="AIFM/Hover-v0"):
        lint_file(_write(tmp_path, "AIFM/Hover-v0:\n  n_envs: 2\n"))
    with pytest.raises(ConfigError, match="invalid YAML"):
        lint_file(_write(tmp_path, "default: [1, 2\n"))
    with pytest.raises(ConfigError, match="mapping"):
        read_yaml(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(ConfigError, match="does not exist"):
        load_hyperparams("ppo", "AIFM/Heading-v0", tmp_path / "missing.yml")
    with pytest.raises(ConfigError, match="unknown algorithm"):
        load_hyperparams("dqn", "AIFM/Heading-v0")


def test_default_entry_schedules_and_overrides(tmp_path: Path) -> None:
    from stable_baselines3.common.utils import LinearSchedule
    from torch import nn

    p = _write(
        tmp_path,
        "default:\n  n_timesteps: 1e5\n  learning_rate: lin_1e-3\n  normalize: true\n"
        "  gamma: 0.98\n  policy_kwargs:\n    activation_fn: relu\n    net_arch: [32]\n",
    )
    hp = load_hyperparams("ppo", "AIFM/Cruise-v0", p, {"n_envs": 3})
    assert hp.key == "default" and hp.n_envs == 3 and hp.n_timesteps == 100_000
    assert hp.normalize_kwargs() == {"gamma": 0.98}
    kw = build_model_kwargs(hp)
    assert isinstance(kw["learning_rate"], LinearSchedule)
    assert kw["learning_rate"](1.0) == pytest.approx(1e-3)
    assert kw["learning_rate"](0.5) == pytest.approx(5e-4)
    assert kw["policy_kwargs"]["activation_fn"] is nn.ReLU
    assert not set(kw) & (set(RESERVED_KEYS) - {"policy_kwargs"})


def test_lint_configs_cli_names_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from aifm.cli import main

    text = (config_dir() / "ppo.yml").read_text()
    for name in ("ppo_mine.yml", "sac-long.yml", "mine.yml"):
        (tmp_path / name).write_text(text)
    assert main(["lint-configs", str(tmp_path / "ppo_mine.yml")]) == 0
    assert main(["lint-configs", "--algo", "ppo", str(tmp_path / "mine.yml")]) == 0
    capsys.readouterr()
    assert main(["lint-configs", str(tmp_path / "mine.yml")]) == 2
    assert "cannot tell the algorithm of mine.yml" in capsys.readouterr().err
    assert main(["lint-configs", str(tmp_path / "nofile.yml")]) == 2
    assert "nofile.yml does not exist" in capsys.readouterr().err
    assert main(["lint-configs", str(tmp_path / "sac-long.yml")]) == 2  # PPO keys, SAC class
    assert "sac-long.yml" in capsys.readouterr().err


def test_algo_without_a_shipped_config_says_so(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no shipped training config for a2c .*pass --config"):
        load_hyperparams("a2c", "AIFM/Heading-v0")


def test_numbers_are_checked_and_yaml_number_strings_accepted() -> None:
    with pytest.raises(ConfigError, match=r"n_steps = 'abc' must be a number \(PPO's default"):
        load_hyperparams("ppo", "AIFM/Heading-v0", overrides={"n_steps": "abc"})
    with pytest.raises(ConfigError, match="gamma = True must be a number"):
        load_hyperparams("ppo", "AIFM/Heading-v0", overrides={"gamma": True})
    # PyYAML reads 1e-3 (no dot) as a string: taken as the number, typed as SB3's default
    strings = {"ent_coef": "1e-3", "n_steps": "64", "learning_rate": "3e-4"}
    hp = load_hyperparams("ppo", "AIFM/Heading-v0", overrides=strings)
    kw = build_model_kwargs(hp)
    assert kw["ent_coef"] == 1e-3 and kw["n_steps"] == 64 and isinstance(kw["n_steps"], int)
    assert kw["learning_rate"] == 3e-4
