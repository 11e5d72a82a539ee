"""``aifm evaluate``: deterministic evaluation of runs and of the classical baseline on fixed
seeds, written as a report.

:func:`evaluate` takes one :class:`EvalSettings` (or its fields as keywords), builds the
controllers (:mod:`aifm.evaluation.controllers`), runs their episodes on the same seeds here
(:func:`aifm.evaluation.episodes.run_episodes`) or on Ray actors
(:class:`aifm.ray.DistributedEvaluator`, the same numbers), replays the traced episode and
writes ``evaluation.json`` (summary and every episode), ``evaluation.md`` (one table, one
column per controller), plots of that episode (trajectory, attitude, actions, forces;
tracking for the tethered task), the learning curve of a run and a GIF of the episode
rendered from ``render_mode="rgb_array"`` (:mod:`aifm.evaluation.report`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError, MissingDependency
from .._extras import require_extra
from .._provenance import versions
from ..envs.registry import SETTINGS, task_of
from .controllers import make_controller
from .episodes import TEST_SEED, Controller, Episode, replay, run_episodes, summarize, torch_threads
from .report import markdown_table, write_pictures, write_report

__all__ = ["EvalSettings", "check_ray_options", "evaluate"]


@dataclass(frozen=True)
class EvalSettings:
    """What :func:`evaluate` does.

    Attributes:
        run_dir: the run folder to evaluate (or ``controller``).
        controller: ``"pid"`` (needs ``env_id``) instead of a run.
        env_id: the env (default: the run's).
        episodes: number of episodes, seeds ``seed, seed + 1, ...``.
        seed: the first seed (default :data:`TEST_SEED`, held out from training).
        compare: other controllers (``"pid"`` or run folders) on the same seeds.
        out: the report folder (default ``RUN_DIR/eval`` or ``runs/eval/<controller>_<env>``).
        model: ``best``, ``final`` or a model ``.zip`` of the run.
        env_kwargs: env configuration on top of the run's.
        setting: ``"default"`` or ``"robust"``: the evaluation setting every id has (the
            core's robust setting: turbulence, worst-case sensors, domain randomisation; see
            :class:`aifm.AifmEnv`), applied under ``env_kwargs``.
        plots, video: write the plots, the GIF.
        trace_episode: the index of the episode plotted and rendered.
        frame_stride: render every ``frame_stride``-th step into the GIF.
        batch: episodes stepped together (local runs).
        num_threads: env-stepping threads of a local run (0: chosen by the core).
        torch_threads: torch's threads for the policy (default 1; 0 keeps torch's setting),
            restored afterwards: one thread is fastest for these small networks and keeps
            the numbers independent of the machine's core count.
        quiet: print nothing.
        ray_address: run the episodes on Ray actors (:mod:`aifm.ray`, ``pip install
            'aifm[ray]'``): ``"local"`` joins the cluster of ``RAY_ADDRESS`` or starts a
            local one, anything else is an address (``"auto"``, ``"ray://host:10001"``).
        ray_actors: actors (default one per CPU), in chunks of about ``episodes / (2
            actors)`` seeds; ``ray_actors`` without ``ray_address``, or ``num_threads`` with
            it, is a :class:`ConfigError`.
    """

    run_dir: str | Path | None = None
    controller: str | None = None
    env_id: str | None = None
    episodes: int = 100
    seed: int = TEST_SEED
    compare: Sequence[str] = ()
    out: str | Path | None = None
    model: str = "best"
    env_kwargs: dict[str, Any] | None = None
    setting: str = "default"
    plots: bool = True
    video: bool = True
    trace_episode: int = 0
    frame_stride: int = 4
    batch: int = 128
    num_threads: int = 0
    torch_threads: int = 1
    quiet: bool = True
    ray_address: str | None = None
    ray_actors: int | None = None

    def check(self) -> None:
        """Refuse contradictory or out-of-range settings (:class:`ConfigError`)."""
        if self.run_dir is None and self.controller is None:
            raise ConfigError("give a run folder or --controller pid")
        if self.run_dir is not None and self.controller is not None:
            raise ConfigError("give either a run folder or --controller, not both")
        if not isinstance(self.episodes, int) or self.episodes < 1:
            raise ConfigError(f"episodes = {self.episodes!r} must be a positive integer")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r} must be a non-negative integer")
        if not 0 <= self.trace_episode < self.episodes:
            raise ConfigError(
                f"trace episode {self.trace_episode} is not in 0..{self.episodes - 1}"
            )
        if self.setting not in SETTINGS:
            raise ConfigError(
                f"setting = {self.setting!r} is not an evaluation setting: expected one of "
                f"{', '.join(SETTINGS)}"
            )
        check_ray_options(self.ray_address, self.ray_actors, self.num_threads)

    def kwargs(self) -> dict[str, Any] | None:
        """``env_kwargs`` with the setting (None: neither given)."""
        if self.setting == "default":
            return self.env_kwargs
        return {"setting": self.setting, **(self.env_kwargs or {})}


def evaluate(settings: EvalSettings | str | Path | None = None, **options: Any) -> dict[str, Any]:
    """Evaluate a run or a controller as ``settings`` say (:class:`EvalSettings`), or
    ``evaluate(run_dir, **options)`` with the fields of :class:`EvalSettings` as keywords.

    Evaluates the run (``run_dir``) or the controller (``controller="pid"`` with ``env_id``)
    on ``episodes`` episodes with seeds ``seed, seed + 1, ...``, and the controllers of
    ``compare`` on the same seeds. Writes under ``out``: ``evaluation.json``,
    ``evaluation.md``, plots (PNG) and ``episode.gif``. Returns the report (the content of
    ``evaluation.json`` plus ``"files"``). With ``ray_address`` the episodes run on Ray
    actors, the local ones bit for bit."""
    if not isinstance(settings, EvalSettings):
        names = {f.name for f in dataclasses.fields(EvalSettings)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise ConfigError(f"evaluate() got unknown option(s) {unknown}")
        settings = EvalSettings(run_dir=settings, **options)
    elif options:
        raise ConfigError("evaluate(settings): give the options in the settings, not beside")
    settings.check()
    if settings.plots or settings.video:  # without matplotlib: the report, and a note
        try:
            require_extra("plot", "aifm evaluate (plots, GIF)")
        except MissingDependency as e:
            settings = dataclasses.replace(settings, plots=False, video=False)
            if not settings.quiet:
                print(f"{e}; writing the report without them (--no-plots --no-video: no note)")
    with torch_threads(settings.torch_threads):
        return _evaluate(settings)


def check_ray_options(
    ray_address: str | None,
    ray_actors: int | None,
    num_threads: int,
    names: tuple[str, str, str] = ("ray_address", "ray_actors", "num_threads"),
) -> None:
    """Refuse options that would be ignored: actors without Ray, local threads with Ray.
    ``names`` are what the caller calls them (the CLI passes its flags)."""
    address, actors, threads = names
    if ray_actors is not None and ray_address is None:
        raise ConfigError(f"{actors} needs {address} (without it the episodes run here)")
    if num_threads and ray_address is not None:
        raise ConfigError(
            f"{threads} sets the threads of a local evaluation; with {address} each actor "
            f"steps on one thread: set the number of actors with {actors}"
        )


#: ``runner(controller, spec, seeds, record)``: the episodes of ``seeds`` in order.
Runner = Callable[[Controller, str, list[int], list[int]], list[Episode]]


@dataclass
class _Plan:
    """The resolved evaluation: the env, its kwargs and the controllers with their specs."""

    env_id: str
    env_kwargs: dict[str, Any]
    controllers: list[tuple[Controller, dict[str, Any]]]
    specs: list[str]
    labels: list[str]


def _plan(s: EvalSettings) -> _Plan:
    primary = str(s.run_dir) if s.run_dir is not None else str(s.controller)
    ctl, eid, kw, desc = make_controller(primary, s.env_id, s.kwargs(), s.model)
    controllers: list[tuple[Controller, dict[str, Any]]] = [(ctl, desc)]
    for c in s.compare:
        other, oeid, _, odesc = make_controller(c, eid, kw, s.model)
        if oeid != eid:
            raise ConfigError(f"cannot compare {c} (trained on {oeid}) on {eid}")
        controllers.append((other, odesc))
    labels: list[str] = []
    for ctl_, _ in controllers:
        name, k = ctl_.name, 2
        while name in labels:
            name = f"{ctl_.name}_{k}"
            k += 1
        labels.append(name)
    return _Plan(eid, kw, controllers, [primary, *s.compare], labels)


def _evaluate(s: EvalSettings) -> dict[str, Any]:
    plan = _plan(s)
    with _episode_runner(s, plan) as (runner, where):
        return _run(s, plan, runner, where)


@contextlib.contextmanager
def _episode_runner(s: EvalSettings, plan: _Plan) -> Iterator[tuple[Runner, dict[str, Any]]]:
    """The runner of local or Ray execution, and a description of where episodes run (for
    the report)."""
    if s.ray_address is None:

        def local(ctl: Controller, spec: str, seeds: list[int], record: list[int]) -> list[Episode]:
            return run_episodes(
                ctl,
                plan.env_id,
                seeds,
                plan.env_kwargs,
                batch=s.batch,
                record=record,
                num_threads=s.num_threads,
                progress=not s.quiet,
            )

        yield local, {"backend": "local"}
        return
    try:  # the Ray back end: an optional extra
        from ..ray import DistributedEvaluator
    except ImportError as e:
        raise ConfigError(str(e)) from e
    address = None if s.ray_address in ("", "local") else s.ray_address
    with DistributedEvaluator(s.ray_actors, torch_threads=s.torch_threads, address=address) as pool:
        where: dict[str, Any] = {"backend": "ray", "actors": pool.num_actors}

        def remote(
            ctl: Controller, spec: str, seeds: list[int], record: list[int]
        ) -> list[Episode]:
            eps = pool.run(
                spec,
                plan.env_id,
                seeds,
                plan.env_kwargs,
                record=record,
                model=s.model,
                progress=not s.quiet,
            )
            where["replaced_actors"] = pool.replaced
            return eps

        yield remote, where


def _run(s: EvalSettings, plan: _Plan, runner: Runner, where: dict[str, Any]) -> dict[str, Any]:
    eid, kw, labels = plan.env_id, plan.env_kwargs, plan.labels
    seeds = list(range(s.seed, s.seed + s.episodes))
    if s.out is not None:
        outp = Path(s.out)
    elif s.run_dir is not None:
        outp = Path(s.run_dir) / "eval"
    else:
        suffix = "" if s.setting == "default" else f"_{s.setting}"
        outp = Path("runs") / "eval" / f"{labels[0]}_{eid.replace('/', '-')}{suffix}"
    outp.mkdir(parents=True, exist_ok=True)
    summaries: dict[str, dict[str, Any]] = {}
    per_episode: dict[str, list[dict[str, Any]]] = {}
    traces: dict[str, dict[str, np.ndarray]] = {}
    frames: list[np.ndarray] = []
    timing: dict[str, float] = {}
    for (c, d), spec, label in zip(plan.controllers, plan.specs, labels, strict=True):
        if not s.quiet and s.model == "best" and Path(str(d.get("model", ""))).name == "model.zip":
            print(
                f"{label}: {d['run']} has no best_model.zip (trained without evaluations): "
                "evaluating its final model.zip"
            )
        t0 = time.perf_counter()
        eps = runner(c, spec, seeds, [s.trace_episode])
        timing[label] = time.perf_counter() - t0
        summaries[label] = summarize(eps)
        per_episode[label] = [e.to_json() for e in eps]
        if not s.quiet:
            sm = summaries[label]
            print(
                f"{label}: success {100 * sm['success_rate']:.1f} %, crash "
                f"{100 * sm['crash_rate']:.1f} %, return {sm['return']['mean']:.1f} "
                f"({s.episodes} episodes, {timing[label]:.1f} s)"
            )
        if s.plots or s.video:
            ep = eps[s.trace_episode]
            assert ep.actions is not None
            want_frames = s.video and label == labels[0]
            try:
                tr, fr = replay(
                    eid, ep.seed, ep.actions, kw, render=want_frames, frame_stride=s.frame_stride
                )
            except (ImportError, AttributeError, NotImplementedError) as e:
                # the renderer is optional: plots still come from a replay without frames
                if not s.quiet:
                    print(f"rendering unavailable ({e}); no GIF")
                tr, fr = replay(eid, ep.seed, ep.actions, kw, render=False)
            traces[label] = tr
            if want_frames:
                frames = fr
    task = task_of(eid)
    report: dict[str, Any] = {
        "env_id": eid,
        "task": task,
        "setting": s.setting,
        "episodes": s.episodes,
        "seeds": [seeds[0], seeds[-1]],
        "env_kwargs": kw,
        "controllers": {lab: d for lab, (_, d) in zip(labels, plan.controllers, strict=True)},
        "summary": summaries,
        "per_episode": per_episode,
        "trace_episode": {"index": s.trace_episode, "seed": seeds[s.trace_episode]},
        "wall_time_s": timing,
        "execution": where,
        "versions": versions(),
    }
    where_ = "" if s.setting == "default" else f" ({s.setting} setting)"
    title = f"{eid}{where_}: {s.episodes} episodes, seeds {seeds[0]}..{seeds[-1]}"
    md = markdown_table(summaries, title)
    files = write_report(outp, report, md)
    files += write_pictures(
        outp,
        traces,
        frames if s.video else [],
        task=task,
        seed=seeds[s.trace_episode],
        run_dir=s.run_dir,
        frame_stride=s.frame_stride,
        plots=s.plots,
    )
    report["files"] = files
    if not s.quiet:
        print(md)
        print(f"report written to {outp}")
    return report
