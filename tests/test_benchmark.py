"""``aifm benchmark`` (aifm.training.benchmark): two tiny PPO trainings on AIFM/Recovery-v1
(2048 env steps each, 6 s episodes), every run and the PID baseline evaluated on 3 held-out
seeds in both settings; the report's files and numbers; bad arguments refused before any
training starts and before the folder is made."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from aifm.cli import main
from aifm.errors import ConfigError
from aifm.evaluation.episodes import TEST_SEED
from aifm.training.benchmark import BenchmarkSettings, benchmark, parse_seeds

pytestmark = pytest.mark.slow  # trains (tests/conftest.py marks tests/training so)

ENV = "AIFM/Recovery-v1"
TINY = ["n_envs=4", "n_steps=128", "batch_size=128", "n_epochs=2"]


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("bench") / "out"
    argv = ["benchmark", "--env", ENV, "--algo", "ppo", "--seeds", "0,1", "--out", str(out)]
    argv += ["--timesteps", "2048", "--episodes", "3", "--eval-freq", "1024"]
    argv += ["--eval-episodes", "3", "--no-progress", "--hyperparams", *TINY]
    assert main(argv) == 0
    return out, json.loads((out / "results.json").read_text())


def test_files(bench: tuple[Path, dict[str, Any]]) -> None:
    out, _ = bench
    for name in ("results.json", "results.md", "learning_curve.png"):
        assert (out / name).is_file(), name
    assert (out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for setting in ("default", "robust"):
        assert (out / "eval" / setting / "evaluation.json").is_file()


def test_results_json(bench: tuple[Path, dict[str, Any]]) -> None:
    _, r = bench
    assert r["training_seeds"] == [0, 1] and r["settings"] == ["default", "robust"]
    assert r["eval_seeds"] == [TEST_SEED, TEST_SEED + 2]
    assert r["key_metric"]["name"] == "recovery_time_s_success"
    assert r["config"]["entry"] == ENV
    for seed in ("0", "1"):
        run = r["runs"][seed]
        assert run["env_steps"] == 2048 and run["wall_time_s"] > 0
    for setting in ("default", "robust"):
        res = r["results"][setting]
        assert set(res["per_seed"]) == {"0", "1"}
        rates = [f["success_rate"] for f in res["per_seed"].values()]
        assert all(0.0 <= v <= 1.0 for v in rates)
        assert 0.0 <= res["baseline"]["success_rate"] <= 1.0
        ag = res["aggregate"]
        assert ag["success_rate"]["mean"] == pytest.approx(np.mean(rates))
        assert ag["success_rate"]["min"] == min(rates) and ag["success_rate"]["max"] == max(rates)
        for q in ("return", "mean_abs_action_change", "energy_j"):
            vals = [f[q] for f in res["per_seed"].values()]
            assert ag[q]["mean"] == pytest.approx(np.mean(vals)), q
    # the evaluation of this setting is aifm evaluate's own report, the baseline in it
    ev = json.loads((Path(r["results"]["robust"]["report"])).read_text())
    assert ev["setting"] == "robust" and ev["episodes"] == 3
    assert (
        ev["summary"]["pid"]["success_rate"] == r["results"]["robust"]["baseline"]["success_rate"]
    )
    lc = r["learning_curve"]
    assert lc["timesteps"] == [1024, 2048] and lc["runs"] == 2


def test_results_md(bench: tuple[Path, dict[str, Any]]) -> None:
    out, _ = bench
    md = (out / "results.md").read_text()
    for setting in ("default", "robust"):
        assert f"| ppo | {setting} | 2 |" in md
        assert f"| pid (baseline) | {setting} |" in md
        assert (
            f"aifm evaluate MY_RUN --compare pid --episodes 3 --seed {TEST_SEED} "
            f"--setting {setting}"
        ) in md


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"seeds": "0,x"}, "not an integer"),
        ({"seeds": "0,,1"}, "comma-separated"),
        ({"seeds": "1,1"}, "twice"),
        ({"seeds": "-1"}, "not in"),
        ({"env_id": "AIFM/Nowhere-v1"}, "unknown environment"),
        ({"algo": "sac"}, "no entry for AIFM/Recovery-v1"),
        ({"algo": "dqn"}, "unknown algorithm"),
        ({"settings": ("windy",)}, "not an evaluation setting"),
        ({"episodes": 0}, "episodes"),
        ({"hyperparams": {"n_stepz": 8}}, "unknown key"),
    ],
)
def test_bad_arguments(tmp_path: Path, changes: dict[str, Any], match: str) -> None:
    out = tmp_path / "never"
    kw: dict[str, Any] = {"env_id": ENV, "out": out, "seeds": "0,1", "timesteps": 64, **changes}
    with pytest.raises(ConfigError, match=match):
        benchmark(BenchmarkSettings(**kw))
    assert not out.exists()


def test_cli_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never"
    assert main(["benchmark", "--env", ENV, "--seeds", "a", "--out", str(out)]) == 2
    assert "aifm: error: --seeds" in capsys.readouterr().err
    assert main(["benchmark", "--env", ENV, "--algo", "td3", "--out", str(out)]) == 2
    assert "no entry for AIFM/Recovery-v1" in capsys.readouterr().err
    assert not out.exists()
    (out / "x").mkdir(parents=True)  # a folder that is not empty is not overwritten
    with pytest.raises(ConfigError, match="not an empty folder"):
        benchmark(BenchmarkSettings(env_id=ENV, out=out))


def test_parse_seeds() -> None:
    assert parse_seeds("0, 1,2") == [0, 1, 2]
    assert parse_seeds([5, np.int64(7)]) == [5, 7]
    with pytest.raises(ConfigError):
        parse_seeds([True])
    with pytest.raises(ConfigError):
        parse_seeds("")
