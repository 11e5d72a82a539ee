"""The stable-baselines3 callbacks and wrapper of a training run (SB3 is imported here, at
the top: :mod:`aifm.training` is the training back end).

* :class:`PeriodicEval` — every ``freq`` env steps, the deterministic policy on the fixed
  validation seeds (the episode runner of ``aifm evaluate``), ``evaluations.csv`` and the
  best model;
* :class:`EpisodeMetrics` — the task metrics of the last 100 training episodes;
* :class:`TimedVecEnv` — the wall time spent stepping the env below it.
"""

from __future__ import annotations

import csv
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

from ..evaluation.controllers import PolicyController
from ..evaluation.episodes import run_episodes, summarize

__all__ = ["EpisodeMetrics", "PeriodicEval", "TimedVecEnv"]


class TimedVecEnv(VecEnvWrapper):
    """Accumulates the wall time spent in ``reset`` and ``step`` of the env below."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.seconds = 0.0
        self.calls = 0
        self._t = 0.0

    def reset(self) -> Any:
        t = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._t = time.perf_counter()
        self.venv.step_async(actions)

    def step_wait(self) -> Any:
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - self._t
        self.calls += 1
        return out


class PeriodicEval(BaseCallback):
    """Every ``freq`` environment steps, evaluate the deterministic policy on the fixed
    validation seeds with :func:`aifm.evaluation.episodes.run_episodes` (the same code as ``aifm
    evaluate``), log ``eval/*``, append to ``evaluations.csv`` and keep the best model
    (highest success rate, then highest mean return) with its ``VecNormalize`` stats."""

    def __init__(
        self,
        env_id: str,
        env_kwargs: dict[str, Any],
        seeds: list[int],
        freq: int,
        run_dir: Path,
        algo: str,
        printer: Any,
    ) -> None:
        super().__init__(verbose=0)
        self.env_id = env_id
        self.env_kwargs = env_kwargs
        self.seeds = seeds
        self.freq = int(freq)
        self.next_at = int(freq)
        self.run_dir = run_dir
        self.algo = algo
        self.printer = printer
        self.best: tuple[float, float] | None = None
        self.best_ts: int | None = None
        self.rows: list[dict[str, Any]] = []
        self.seconds = 0.0

    def _on_step(self) -> bool:
        if self.freq > 0 and self.num_timesteps >= self.next_at:
            while self.next_at <= self.num_timesteps:
                self.next_at += self.freq
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, Any]:
        t0 = time.perf_counter()
        vn = self.model.get_vec_normalize_env()
        ctl = PolicyController.from_vecnormalize(self.model, vn, name=self.algo)
        eps = run_episodes(ctl, self.env_id, self.seeds, self.env_kwargs)
        s = summarize(eps)
        row: dict[str, Any] = {
            "timesteps": int(self.num_timesteps),
            "success_rate": s["success_rate"],
            "crash_rate": s["crash_rate"],
            "mean_return": s["return"]["mean"],
            "std_return": s["return"]["std"],
            "mean_length": s["length"]["mean"],
        }
        for m, st in s["metrics"].items():
            if not m.endswith("_success"):
                row[m] = st["mean"]
        self.logger.record("eval/success_rate", s["success_rate"])
        self.logger.record("eval/crash_rate", s["crash_rate"])
        self.logger.record("eval/mean_reward", s["return"]["mean"])
        self.logger.record("eval/mean_ep_length", s["length"]["mean"])
        for m, st in s["metrics"].items():
            if st["mean"] is not None and not m.endswith("_success"):
                self.logger.record(f"eval/{m}", st["mean"])
        key = (s["success_rate"], s["return"]["mean"] or -np.inf)
        new_best = self.best is None or key > self.best
        if new_best:
            self.best, self.best_ts = key, int(self.num_timesteps)
            self.model.save(self.run_dir / "best_model.zip")
            if vn is not None:
                vn.save(str(self.run_dir / "best_vecnormalize.pkl"))
        row["best"] = new_best
        self.rows.append(row)
        _write_csv(self.run_dir / "evaluations.csv", self.rows)
        self.seconds += time.perf_counter() - t0
        self.printer(
            f"eval @ {self.num_timesteps:>9,d} steps: success "
            f"{100 * s['success_rate']:5.1f} %, crash {100 * s['crash_rate']:5.1f} %, "
            f"return {s['return']['mean']:8.1f}" + ("  (new best)" if new_best else "")
        )
        return row


class EpisodeMetrics(BaseCallback):
    """Log the mean of every task metric over the last 100 training episodes as
    ``episode/<metric>``, and the env-stepping share of the wall time as
    ``time/env_fraction``."""

    def __init__(self, metric_names: list[str], timer: Any, t_start: float) -> None:
        super().__init__(verbose=0)
        self.names = metric_names
        self.buf: deque[dict[str, float]] = deque(maxlen=100)
        self.timer = timer
        self.t_start = t_start

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=False):
            if done and "is_success" in info:
                self.buf.append({m: info[m] for m in self.names if m in info})
        return True

    def _on_rollout_end(self) -> None:
        if self.buf:
            for m in self.names:
                vals = [b[m] for b in self.buf if m in b and np.isfinite(b[m])]
                if vals:
                    self.logger.record(f"episode/{m}", float(np.mean(vals)))
        wall = time.perf_counter() - self.t_start
        if wall > 0:
            self.logger.record("time/env_fraction", self.timer.seconds / wall)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
