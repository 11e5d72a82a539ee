"""``aifm benchmark``: train an algorithm on several seeds with its shipped config, evaluate
every run and the classical baseline on the same held-out seeds in both evaluation settings,
and write one comparable report.

:func:`benchmark` takes one :class:`BenchmarkSettings`. For each training seed it calls
:func:`aifm.training.train.train` (the entry of ``training_configs/<algo>.yml`` for the env id:
a benchmark refuses ids that only the ``default`` entry covers) into ``OUT/runs/<algo>_seed<S>``,
then, per setting, one :func:`aifm.evaluation.evaluate.evaluate` of every run with ``pid``
compared on the held-out seeds ``eval_seed .. eval_seed + episodes - 1`` (default
:data:`~aifm.evaluation.episodes.TEST_SEED`) into ``OUT/eval/<setting>/`` (its
``evaluation.json`` and ``evaluation.md``). ``OUT`` then holds:

* ``results.json``: per training seed and aggregated over the seeds (mean, std, min, max) the
  success rate, crash rate, mean return, the task's key metric (median over the episodes, as
  ``docs/tasks.md``'s baseline table), ``mean_abs_action_change`` and energy [J] (episode
  means), per setting; the baseline's figures; env steps and wall time [s] of each training
  (the whole :func:`~aifm.training.train.train` call, its periodic evaluations included;
  ``learn_wall_time_s`` is SB3's ``learn`` alone);
  the learning curve's numbers and the equivalent ``aifm evaluate`` commands;
* ``results.md``: one row per algorithm × setting plus the baseline's row per setting, and the
  command that evaluates a run of one's own on the same seeds and settings;
* ``learning_curve.png``: success rate and return of the runs' periodic evaluations (their
  ``evaluations.csv``, on the validation seeds) against env steps, mean and min–max over the
  seeds, the baseline on the same validation seeds dashed (needs the ``plot`` extra).

Every argument is checked (:meth:`BenchmarkSettings.check`, :class:`aifm.ConfigError`) before
the first training starts and before ``OUT`` is created.
"""

from __future__ import annotations

import json
import math
import shlex
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._extras import require_extra
from .._provenance import versions
from .._validate import SEED_MAX
from ..envs.registry import ENV_SPECS, SETTINGS, task_of
from ..evaluation.episodes import TEST_SEED
from ..evaluation.evaluate import EvalSettings, evaluate
from ..runs import ALGOS, algo_class, read_yaml
from .hyperparams import check_env_kwargs, default_config_file, load_hyperparams
from .train import TrainResult, train

__all__ = [
    "KEY_METRICS",
    "BenchmarkSettings",
    "benchmark",
    "parse_seeds",
]

#: Task → (metric of :func:`aifm.evaluation.episodes.summarize`, label): the key metric of
#: ``docs/tasks.md``'s baseline table, reported as the median over the episodes.
KEY_METRICS: dict[str, tuple[str, str]] = {
    "tethered": ("rmse_frequency_hz", "RMS frequency error [Hz]"),
    "cruise": ("rmse_altitude_m", "RMS altitude error [m]"),
    "heading": ("abs_final_heading_error_deg", "|final heading error| [°]"),
    "altitude": ("rmse_altitude_second_half_m", "RMS altitude error, second half [m]"),
    "gust": ("max_altitude_loss_m", "max altitude loss [m]"),
    "recovery": ("recovery_time_s_success", "recovery time of the successes [s]"),
    "waypoints": ("gates_passed", "gates passed (of 4)"),
}

_QUANTITIES = (
    "success_rate",
    "crash_rate",
    "return",
    "key_metric",
    "mean_abs_action_change",
    "energy_j",
)
"""The per-run figures of a setting (:func:`_figures`), aggregated over the training seeds."""


def parse_seeds(seeds: str | Sequence[int]) -> list[int]:
    """Training seeds from ``"0,1,2"`` (or a sequence of ints): distinct integers in
    0..2**64-1, at least one; else :class:`aifm.ConfigError` naming the bad entry."""
    if isinstance(seeds, str):
        items: list[Any] = [s.strip() for s in seeds.split(",")]
        if not seeds.strip() or any(not s for s in items):
            raise ConfigError(
                f"--seeds {seeds!r}: expected comma-separated non-negative integers, e.g. 0,1,2"
            )
    else:
        items = list(seeds)
    out: list[int] = []
    for s in items:
        try:
            if isinstance(s, bool) or (not isinstance(s, str) and int(s) != s):
                raise ValueError
            v = int(s)
        except (TypeError, ValueError) as e:
            raise ConfigError(
                f"--seeds: {s!r} is not an integer (expected comma-separated non-negative "
                "integers, e.g. 0,1,2)"
            ) from e
        if not 0 <= v <= SEED_MAX:
            raise ConfigError(f"--seeds: {v} is not in 0..{SEED_MAX}")
        if v in out:
            raise ConfigError(f"--seeds: seed {v} is given twice")
        out.append(v)
    if not out:
        raise ConfigError("--seeds: give at least one training seed, e.g. 0,1,2")
    return out


@dataclass(frozen=True)
class BenchmarkSettings:
    """What :func:`benchmark` does.

    Attributes:
        env_id: a registered env id (``"AIFM/Recovery-v1"``).
        out: the benchmark folder; must not exist or be empty.
        algo: the algorithm (``ppo``, ``sac``, ``td3``, ``a2c``); its shipped config
            ``training_configs/<algo>.yml`` must have an entry for ``env_id``.
        seeds: the training seeds (``"0,1,2"`` or ints; :func:`parse_seeds`).
        settings: the evaluation settings (default both, :data:`aifm.envs.registry.SETTINGS`).
        timesteps: env steps per training (default the entry's ``n_timesteps``).
        episodes: held-out evaluation episodes per controller and setting.
        eval_seed: first held-out seed (default :data:`TEST_SEED`).
        eval_freq: env steps between the runs' periodic evaluations (≥ 1: they make the
            learning curve and pick the evaluated ``best_model.zip``).
        eval_episodes: episodes of each periodic evaluation (validation seeds).
        hyperparams: overrides of the shipped entry (as ``aifm train --hyperparams``;
            recorded in ``results.json``; a benchmark of the shipped config has none).
        num_threads: env workers of each training (0: chosen by the trainer).
        progress: show progress bars (tqdm; SB3's bar during each training).
    """

    env_id: str
    out: str | Path
    algo: str = "ppo"
    seeds: str | Sequence[int] = (0, 1, 2)
    settings: Sequence[str] = SETTINGS
    timesteps: int | None = None
    episodes: int = 100
    eval_seed: int = TEST_SEED
    eval_freq: int = 50_000
    eval_episodes: int = 20
    hyperparams: dict[str, Any] = field(default_factory=dict)
    num_threads: int = 0
    progress: bool = True

    def check(self) -> list[int]:
        """Refuse bad settings (:class:`aifm.ConfigError`) without writing anything; returns
        the training seeds."""
        seeds = parse_seeds(self.seeds)
        if self.env_id not in ENV_SPECS:
            task_of(self.env_id)  # the message listing tasks and ids for anything unknown
            raise ConfigError(
                f"--env {self.env_id!r}: the benchmark takes a registered id "
                f"({', '.join(ENV_SPECS)}), not a task name"
            )
        algo = str(self.algo).lower()
        if algo not in ALGOS:
            algo_class(algo)  # raises the unknown-algorithm ConfigError
        if not default_config_file(algo).exists():
            raise ConfigError(
                f"--algo {algo}: no shipped training config {default_config_file(algo)}"
            )
        for name, v, low in (
            ("timesteps", self.timesteps, 1),
            ("episodes", self.episodes, 1),
            ("eval-freq", self.eval_freq, 1),
            ("eval-episodes", self.eval_episodes, 1),
            ("num-threads", self.num_threads, 0),
        ):
            if v is None and name == "timesteps":
                continue
            if not isinstance(v, int) or isinstance(v, bool) or v < low:
                raise ConfigError(f"--{name} {v!r} must be an integer ≥ {low}")
        if not isinstance(self.eval_seed, int) or not 0 <= self.eval_seed <= SEED_MAX:
            raise ConfigError(f"eval_seed {self.eval_seed!r} must be in 0..{SEED_MAX}")
        if isinstance(self.settings, str) or not self.settings:
            raise ConfigError(
                f"settings = {self.settings!r}: give a sequence of evaluation settings "
                f"({', '.join(SETTINGS)}), at least one"
            )
        for s in self.settings:
            if s not in SETTINGS:
                raise ConfigError(
                    f"--setting {s!r} is not an evaluation setting: expected one of "
                    f"{', '.join(SETTINGS)}"
                )
        hp = load_hyperparams(algo, self.env_id, None, dict(self.hyperparams))
        if hp.key != self.env_id:
            raise ConfigError(
                f"{hp.source} has no entry for {self.env_id} (only its 'default' would apply): "
                f"the benchmark trains {algo} with a shipped per-env config; shipped for "
                f"{self.env_id}: {', '.join(_shipped_algos(self.env_id)) or 'none'}"
            )
        check_env_kwargs(self.env_id, hp.env_kwargs)
        out = Path(self.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise ConfigError(f"--out {out} exists and is not an empty folder: choose another")
        return seeds


def _shipped_algos(env_id: str) -> list[str]:
    """The algorithms whose shipped config has an entry for ``env_id``."""
    out = []
    for a in ALGOS:
        f = default_config_file(a)
        if f.exists() and env_id in read_yaml(f):
            out.append(a)
    return out


def _num(v: Any) -> float | None:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _figures(summary: dict[str, Any], key: str) -> dict[str, float | None]:
    """One controller's figures of an evaluation: success and crash rate (fractions), mean
    return, the key metric's median, mean ``mean_abs_action_change``, mean energy [J]."""
    m = summary["metrics"]
    return {
        "success_rate": float(summary["success_rate"]),
        "crash_rate": float(summary["crash_rate"]),
        "return": _num(summary["return"]["mean"]),
        "key_metric": _num(m.get(key, {}).get("median")),
        "mean_abs_action_change": _num(m.get("mean_abs_action_change", {}).get("mean")),
        "energy_j": _num(m.get("energy_used_j", {}).get("mean")),
    }


def _spread(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """Mean, std (population), min and max over the training seeds (``None`` values left
    out; ``n`` counts the values used)."""
    a = np.array([v for v in values if v is not None], dtype=np.float64)
    if a.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {
        "mean": float(a.mean()),
        "std": float(a.std()),
        "min": float(a.min()),
        "max": float(a.max()),
        "n": int(a.size),
    }


def _eval_command(run: str, episodes: int, seed: int, setting: str) -> str:
    """The ``aifm evaluate`` command that evaluates ``run`` as the benchmark does."""
    parts = ["aifm", "evaluate", run, "--compare", "pid", "--episodes", str(episodes)]
    parts += ["--seed", str(seed), "--setting", setting]
    return shlex.join(parts)


def _read_curve(csv_path: Path) -> dict[str, np.ndarray]:
    """``timesteps``, ``success_rate`` and ``mean_return`` of a run's ``evaluations.csv``."""
    import csv

    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols: dict[str, np.ndarray] = {}
    for k in ("timesteps", "success_rate", "mean_return"):
        cols[k] = np.array(
            [float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows], dtype=np.float64
        )
    return cols


def learning_curves(run_dirs: Sequence[Path]) -> dict[str, Any]:
    """The runs' periodic evaluations on one grid of env steps (the union of theirs; each run
    interpolated linearly, held at its ends): ``timesteps`` and, for ``success_rate``
    (fraction) and ``mean_return``, the ``mean``, ``min``, ``max`` and ``std`` over the runs.
    Empty if no run has an ``evaluations.csv``."""
    curves = [_read_curve(rd / "evaluations.csv") for rd in run_dirs]
    curves = [c for c in curves if c["timesteps"].size]
    if not curves:
        return {}
    grid = np.unique(np.concatenate([c["timesteps"] for c in curves]))
    out: dict[str, Any] = {"timesteps": grid.astype(np.int64).tolist(), "runs": len(curves)}
    for k in ("success_rate", "mean_return"):
        ys = np.vstack([np.interp(grid, c["timesteps"], c[k]) for c in curves])
        out[k] = {
            "mean": ys.mean(axis=0).tolist(),
            "std": ys.std(axis=0).tolist(),
            "min": ys.min(axis=0).tolist(),
            "max": ys.max(axis=0).tolist(),
        }
    return out


def _plot_curve(
    curve: dict[str, Any], baseline: dict[str, Any] | None, title: str, path: Path
) -> Path | None:
    """``learning_curve.png`` of :func:`learning_curves` (None without matplotlib)."""
    try:
        require_extra("plot", "aifm benchmark (learning_curve.png)", "matplotlib")
    except ImportError as e:
        print(f"{e}; no learning_curve.png")
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(curve["timesteps"], dtype=np.float64)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for a, key, scale, label in (
        (ax[0], "success_rate", 100.0, "success rate [%]"),
        (ax[1], "mean_return", 1.0, "episode return"),
    ):
        c = curve[key]
        a.fill_between(
            x,
            scale * np.asarray(c["min"]),
            scale * np.asarray(c["max"]),
            color="#1f5fa8",
            alpha=0.25,
            label=f"min–max over {curve['runs']} seeds",
        )
        a.plot(x, scale * np.asarray(c["mean"]), "o-", color="#1f5fa8", label="mean")
        if baseline is not None:
            v = baseline["success_rate"] if key == "success_rate" else baseline["return"]["mean"]
            if v is not None:
                a.axhline(
                    scale * v, color="k", ls="--", lw=1, label="PID baseline (validation seeds)"
                )
        a.set(xlabel="environment steps", ylabel=label)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_ylim(-3, 103)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cell(st: dict[str, Any], scale: float = 1.0, digits: int = 3) -> str:
    """``mean (min–max, std s)`` of a spread, or a single value (the baseline's)."""

    def f(v: float | None) -> str:
        return "–" if v is None else f"{scale * v:.{digits}g}"

    if "mean" not in st:
        return f(st.get("value"))
    if st["mean"] is None:
        return "–"
    if st["n"] <= 1:
        return f(st["mean"])
    return f"{f(st['mean'])} ({f(st['min'])}–{f(st['max'])}, std {f(st['std'])})"


def _markdown(res: dict[str, Any]) -> str:
    """``results.md``: one row per algorithm × setting plus the baseline's row per setting."""
    key_label = res["key_metric"]["label"]
    n = len(res["training_seeds"])
    over = res["config"]["overrides"]
    overrides = f", overrides `{json.dumps(over)}`" if over else ""
    lines = [
        f"# Benchmark: {res['algo'].upper()} on {res['env_id']}",
        "",
        f"{n} training seeds ({', '.join(map(str, res['training_seeds']))}) with "
        f"`{res['config']['source']}:{res['config']['entry']}`"
        + overrides
        + f"; each run's `{res['evaluated_model']}` model and the PID baseline evaluated on the "
        f"same {res['episodes']} held-out seeds {res['eval_seeds'][0]}..{res['eval_seeds'][1]}. "
        f"Algorithm rows: mean over the seeds (min–max, std); the key metric is the median over "
        f"the episodes, action change and energy are episode means.",
        "",
        "| algorithm | setting | seeds | success [%] | crash [%] | return | "
        f"{key_label} (median) | mean_abs_action_change | energy [J] | env steps | "
        "training wall time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    steps_list = [int(r["env_steps"]) for r in res["runs"].values()]
    steps = (
        f"{steps_list[0]:,d}"
        if min(steps_list) == max(steps_list)
        else f"{_cell(_spread(steps_list), digits=6)}"
    )
    wall = _spread([r["wall_time_s"] for r in res["runs"].values()])
    for setting, r in res["results"].items():
        ag = r["aggregate"]
        lines.append(
            f"| {res['algo']} | {setting} | {n} | {_cell(ag['success_rate'], 100)} | "
            f"{_cell(ag['crash_rate'], 100)} | {_cell(ag['return'])} | "
            f"{_cell(ag['key_metric'])} | {_cell(ag['mean_abs_action_change'])} | "
            f"{_cell(ag['energy_j'])} | {steps} | {_cell(wall)} |"
        )
    for setting, r in res["results"].items():
        b = {k: {"value": v} for k, v in r["baseline"].items()}
        lines.append(
            f"| pid (baseline) | {setting} | – | {_cell(b['success_rate'], 100)} | "
            f"{_cell(b['crash_rate'], 100)} | {_cell(b['return'])} | {_cell(b['key_metric'])} | "
            f"{_cell(b['mean_abs_action_change'])} | {_cell(b['energy_j'])} | – | – |"
        )
    lines += ["", "## Per training seed", ""]
    lines.append("| seed | setting | success [%] | return | env steps | wall time [s] | run |")
    lines.append("|---|---|---|---|---|---|---|")
    for setting, r in res["results"].items():
        for seed, f in r["per_seed"].items():
            run = res["runs"][seed]
            lines.append(
                f"| {seed} | {setting} | {_cell({'value': f['success_rate']}, 100)} | "
                f"{_cell({'value': f['return']})} | {run['env_steps']} | "
                f"{run['wall_time_s']:.1f} | `{run['run_dir']}` |"
            )
    lines += [
        "",
        "## Your own run on the same seeds and settings",
        "",
        "Evaluate a run folder of `aifm train` (`MY_RUN`) exactly as these runs were, next to "
        "the baseline:",
        "",
        "```sh",
        *[
            _eval_command("MY_RUN", res["episodes"], res["eval_seeds"][0], st)
            for st in res["results"]
        ],
        "```",
        "",
        "and compare its `evaluation.md` with the rows above (the per-episode numbers of these "
        "runs are in `eval/<setting>/evaluation.json`).",
        "",
    ]
    return "\n".join(lines)


def benchmark(settings: BenchmarkSettings) -> dict[str, Any]:
    """Train, evaluate and report as ``settings`` say (see the module docstring); returns the
    content of ``results.json`` plus ``"files"`` (the paths written). A training interrupted
    (Ctrl-C, SIGTERM) keeps its run folder and raises :class:`KeyboardInterrupt`."""
    s = settings
    seeds = s.check()
    require_extra("train", "aifm benchmark", "tqdm")
    from tqdm import tqdm

    algo = str(s.algo).lower()
    hp = load_hyperparams(algo, s.env_id, None, dict(s.hyperparams))
    task = task_of(s.env_id)
    key, key_label = KEY_METRICS[task]
    out = Path(s.out)
    out.mkdir(parents=True, exist_ok=True)
    setting_list = list(dict.fromkeys(s.settings))
    bar = tqdm(
        total=len(seeds) + len(setting_list),
        desc="benchmark",
        unit="stage",
        disable=not s.progress,
    )
    runs: dict[str, TrainResult] = {}
    run_wall: dict[str, float] = {}
    try:
        for seed in seeds:
            bar.set_description(f"training seed {seed}")
            t0 = time.perf_counter()
            res = train(
                algo=algo,
                env_id=s.env_id,
                timesteps=s.timesteps,
                seed=seed,
                out=out / "runs" / f"{algo}_seed{seed}",
                hyperparams=dict(s.hyperparams),
                eval_freq=s.eval_freq,
                eval_episodes=s.eval_episodes,
                checkpoint_freq=0,
                num_threads=s.num_threads,
                progress_bar=s.progress,
                verbose=0,
            )
            run_wall[str(seed)] = time.perf_counter() - t0
            if res.status == "interrupted":
                raise KeyboardInterrupt
            runs[str(seed)] = res
            bar.update()
        results: dict[str, Any] = {}
        commands: dict[str, str] = {}
        for setting in setting_list:
            bar.set_description(f"evaluating ({setting})")
            dirs = [runs[str(sd)].run_dir for sd in seeds]
            rep = evaluate(
                EvalSettings(
                    run_dir=dirs[0],
                    compare=[*dirs[1:], "pid"],
                    episodes=s.episodes,
                    seed=s.eval_seed,
                    setting=setting,
                    out=out / "eval" / setting,
                    plots=False,
                    video=False,
                    quiet=True,
                )
            )
            by_run = {str(d.get("run")): lab for lab, d in rep["controllers"].items() if "run" in d}
            pid_label = next(
                lab for lab, d in rep["controllers"].items() if d.get("controller") == "pid"
            )
            per_seed = {
                str(sd): _figures(rep["summary"][by_run[str(d)]], key)
                for sd, d in zip(seeds, dirs, strict=True)
            }
            results[setting] = {
                "per_seed": per_seed,
                "aggregate": {q: _spread([f[q] for f in per_seed.values()]) for q in _QUANTITIES},
                "baseline": _figures(rep["summary"][pid_label], key),
                "report": str(out / "eval" / setting / "evaluation.json"),
            }
            commands[setting] = _eval_command(dirs[0], s.episodes, s.eval_seed, setting)
            bar.update()
    finally:
        bar.close()
    curve = learning_curves([Path(r.run_dir) for r in runs.values()])
    first = next(iter(runs.values()))
    base_path = Path(first.run_dir) / "baseline_eval.json"
    baseline_val = json.loads(base_path.read_text()) if base_path.exists() else None
    report: dict[str, Any] = {
        "env_id": s.env_id,
        "task": task,
        "algo": algo,
        "training_seeds": seeds,
        "settings": setting_list,
        "episodes": s.episodes,
        "eval_seeds": [s.eval_seed, s.eval_seed + s.episodes - 1],
        "evaluated_model": "best",
        "key_metric": {"name": key, "label": key_label, "statistic": "median over episodes"},
        "config": {
            "source": hp.source,
            "entry": hp.key,
            "overrides": dict(s.hyperparams),
            "n_timesteps": hp.n_timesteps,
            "n_envs": hp.n_envs,
            "eval_freq": s.eval_freq,
            "eval_episodes": s.eval_episodes,
        },
        "runs": {
            sd: {
                "run_dir": r.run_dir,
                "status": r.status,
                "env_steps": r.timesteps,
                "wall_time_s": run_wall[sd],
                "learn_wall_time_s": r.wall_s,
                "steps_per_s": r.steps_per_s,
                "best_timesteps": r.best_timesteps,
                "best_validation_success_rate": r.best_success_rate,
            }
            for sd, r in runs.items()
        },
        "results": results,
        "learning_curve": {
            **curve,
            "validation_baseline": None
            if baseline_val is None
            else {
                "success_rate": baseline_val["success_rate"],
                "return": baseline_val["return"]["mean"],
            },
        },
        "evaluate_commands": commands,
        "versions": versions(),
    }
    files = []
    (out / "results.md").write_text(_markdown(report))
    files.append(str(out / "results.md"))
    if curve:
        png = _plot_curve(
            curve,
            baseline_val,
            f"{algo.upper()} on {s.env_id}: validation evaluations, {len(runs)} seeds",
            out / "learning_curve.png",
        )
        if png is not None:
            files.append(str(png))
    with open(out / "results.json", "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    files.insert(0, str(out / "results.json"))
    report["files"] = files
    return report
