"""The Gymnasium environment over the Rust core (:mod:`aifm._core`): one vehicle, one task."""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from .. import _core
from .._errors import ActionError, ConfigError
from .._validate import SEED_MAX, check_action_values, check_int, check_real, draw_seed
from ..config import build_overrides, to_json
from ..viz.renderer import Renderer
from .registry import task_of, versioned

__all__ = ["AifmEnv"]

_RESET_OPTIONS = {"target_heading", "initial_heading", "gates"}
#: Gates per waypoints episode (``aifm_core::task::waypoints::GATES``).
_GATES = 4


def _check_gates(v: Any) -> list[list[float]]:
    """The ``gates`` reset option as 4 finite ``[x, y, z]`` lists [m] (the core checks the
    ranges); raises :class:`ConfigError` naming the problem."""
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"reset option gates must be {_GATES} [x, y, z] triples [m]: {e}") from e
    if a.shape != (_GATES, 3):
        raise ConfigError(
            f"reset option gates must have shape ({_GATES}, 3) ([x, y, z] metres per gate), "
            f"got {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ConfigError("reset option gates must be finite")
    return [[float(x) for x in row] for row in a]


class AifmEnv(gym.Env[np.ndarray, np.ndarray]):
    """AIFM flapping-wing micro air vehicle (15 g, tailed, one motor; Rust core).

    ## Description
    A 15 g Penaud-tailed flapping-wing MAV whose two wings are driven by one motor through the
    Asymmetric In-phase Flapping Mechanism: shifting the gearbox sideways by ``c`` changes the
    left and right flapping amplitudes while the wings stay in phase, giving a yaw moment
    (about 0.38 mN m per mm) without a rudder. The simulator integrates the linkage kinematics,
    the crank dynamics with the DC motor, DeLaurier strip aerodynamics on every wing strip, the
    tail and body drag and a 6-DOF rigid body (free flight) at a fixed physics step; the
    environment acts at 50 Hz. Tasks:

    * ``tethered`` (``AIFM/Tethered-v0``): the body is held fixed in a 5 m/s airflow (the seed
      paper's test bed); track a commanded cycle-mean yaw moment and flapping frequency that
      change every 2-4 s.
    * ``cruise`` (``AIFM/Cruise-v0``): free flight; hold altitude and airspeed under light
      (MAV-scale) Dryden turbulence.
    * ``heading`` (``AIFM/Heading-v0``): free flight; turn to a random heading within ±180° and
      hold it without losing altitude.
    * ``altitude`` (``AIFM/Altitude-v1``): free flight; track a random schedule of four altitude
      steps and ramps of 2-8 m (30 s) with the throttle, holding the start heading. Success:
      RMS altitude error over the second half < 0.5 m, no crash.
    * ``gust`` (``AIFM/Gust-v1``): free flight in moderate turbulence; hold altitude and the
      start heading through three MIL-F-8785C discrete gusts (vertical 0.3-1 m/s, lateral and
      head/tail 0.5-1.5 m/s, ramp lengths 1-5 m, held 1-3 s). Success: no crash, altitude loss
      < 1.5 m and heading error < 15° throughout.
    * ``recovery`` (``AIFM/Recovery-v1``): free flight from a random upset (bank ±120°, pitch
      ±60° about trim, rates ±3 rad/s, airspeed 2-9 m/s; 40 m up). Success: within 5 s a
      stretch of 1 s with cycle-mean |bank| < 10°, |pitch − trim pitch| < 10°, |p, q, r| <
      0.5 rad/s; no ground contact. ``info["altitude_loss_m"]`` at the end.
    * ``waypoints`` (``AIFM/Waypoints-v1``): free flight in light turbulence through 4 random
      gates in order (spheres of radius 2 m, legs of 15-40 m, turns up to 90°, altitude
      changes up to 5 m within the measured 0.9 m/s climb rate; the measured turn radius is
      6.1 m), navigating on a GNSS-like position fix (10 Hz, 0.12 s late, 0.5 m wander and
      0.2 m noise per axis). Success: every gate passed in order within 60 s, no crash.

    docs/tasks.md describes each task (why it is hard, observation, reward, baseline figures).

    ## Action Space
    ``Box(-1, 1, (2,), float32)`` (values outside are clipped):

    | index | action | mapping |
    |---|---|---|
    | 0 | gearbox offset command | × 5 mm actuator travel; > 0 toward the right wing (turns left) |
    | 1 | throttle | ESC duty = (a + 1) / 2 |

    The gearbox follows its command through a rate-limited first-order servo (50 ms, 20 mm/s).

    ## Observation Space
    ``Box(low, high, (n,), float32)``; the layout, units and bounds are in
    ``env.unwrapped.obs_fields`` (and the README). Free-flight tasks share a 20-entry block:

    | index | observation | unit |
    |---|---|---|
    | 0 | altitude error (altitude − target) | m |
    | 1 | climb rate (world z) | m/s |
    | 2 | airspeed − trim airspeed | m/s |
    | 3, 4 | roll (> 0 right wing down), pitch (> 0 nose up) | rad |
    | 5-7 | body rates p, q, r (FLU) | rad/s |
    | 8-10 | air-relative velocity, body axes (FLU) | m/s |
    | 11 | gearbox offset / travel | - |
    | 12 | flapping frequency | Hz |
    | 13, 14 | sin, cos of the crank angle (flap phase) | - |
    | 15, 16 | previous action | - |
    | 17-19 | cycle-mean climb rate, roll, yaw rate (τ = 0.2 s) | m/s, rad, rad/s |

    ``cruise`` adds the cycle-mean airspeed error (21 entries); ``heading`` adds the heading
    error ψ* − ψ and its sine and cosine (23 entries); ``tethered`` has its own 12 entries
    (frequency and yaw-moment errors, values, targets, offset, flap phase, previous action,
    motor current). The suite's tasks use the v1 sensed layout only (``docs/tasks.md``):
    ``altitude`` 26 entries, ``gust`` 25, ``recovery`` 23, ``waypoints`` 27 (after the block:
    the bearing error to the next gate from the GNSS-like fix and the estimated heading, its
    sine and cosine, the horizontal distance to the gate [m], the gates left; the altitude
    error is to the next gate's altitude). On the v1 ids the sensed layout
    replaces indices 8-10 by the accelerometer and appends motor current and battery voltage.

    ## Rewards
    The sum of named, bounded terms reported in ``info["reward_<term>"]`` (sum in [0, 1]):

    * tethered: ``frequency`` 0.45·s/(s+|Δf|) (s = 0.2 Hz), ``yaw_moment`` 0.45·s/(s+|ΔM|)
      (s = 0.2 mN m), ``smoothness`` 0.1·(1 − |Δa|²/8);
    * cruise: ``altitude`` 0.4 (s = 0.5 m), ``airspeed`` 0.3 (s = 0.5 m/s), ``attitude`` 0.2
      (cycle-mean roll, s = 0.15 rad), ``smoothness`` 0.1;
    * heading: ``heading`` 0.5 (s = 0.15 rad), ``altitude`` 0.25 (s = 0.5 m), ``attitude`` 0.15
      (bank beyond 35°, s = 0.3 rad), ``smoothness`` 0.1;
    * altitude: ``altitude`` 0.5 (to the schedule, s = 0.5 m), ``heading`` 0.2 (s = 0.15 rad),
      ``attitude`` 0.2 (cycle-mean roll, s = 0.15 rad), ``smoothness`` 0.1;
    * gust: ``altitude`` 0.4 (s = 0.5 m), ``heading`` 0.3 (s = 0.15 rad), ``attitude`` 0.2
      (s = 0.15 rad), ``smoothness`` 0.1;
    * recovery: ``bank`` 0.3 (cycle-mean, s = 0.2 rad), ``pitch`` 0.25 (about trim, s = 0.2
      rad), ``rates`` 0.2 (largest cycle-mean body rate, s = 0.5 rad/s), ``altitude`` 0.15
      (altitude lost, s = 1 m), ``smoothness`` 0.1;
    * waypoints: ``gate`` 0.2 on the step a gate is passed, ``progress`` 0.4·(1 + clamp(closing
      speed / trim speed, ±1))/2 toward the next gate, ``altitude`` 0.2 (to the gate's, s =
      1 m), ``attitude`` 0.1 (bank beyond 35°, s = 0.3 rad), ``smoothness`` 0.1; after the
      last gate ``gate`` and ``progress`` pay their maximum to the time limit.

    ## Starting State
    Free flight starts on the trimmed periodic orbit at 5 m/s (found once per environment by
    a Newton search on the flapping 6-DOF model), 20 m up, with a random heading and small
    random perturbations of attitude, speed, rates and crank speed; recovery starts 40 m up
    in a drawn upset (bank to ±120°, pitch ±60°, rates to ±3 rad/s, airspeed 2-9 m/s). The
    tethered task starts with the crank at 4.4 Hz and the gearbox centred.

    ## Episode End
    ``terminated``: free flight leaves its envelope (ground, altitude error > 10 m (altitude:
    15 m from the schedule), bank > 80°, pitch > 60°, airspeed outside 1.5-15 m/s; recovery:
    ground or airspeed > 20 m/s only) or the physics diverges (``info["diverged"]``).
    ``truncated``: the time limit (tethered 10 s, cruise, heading and gust 20 s, altitude 30 s,
    recovery 6 s, waypoints 60 s at 50 Hz) handled by the core; the waypoints episode goes on
    after its last gate. At the episode end ``info`` carries
    ``is_success`` and the task metrics.

    ## Reset
    ``reset(seed=None, options=None)``: ``seed`` (integer in 0..=2**64-1) reseeds the core's
    random stream; without one the first reset seeds from OS entropy (a seed in 0..2**63,
    recorded as ``np_random_seed``: ``reset(seed=env.unwrapped.np_random_seed)`` replays the
    episode) and later ones continue the stream. ``options`` (free flight only; other tasks
    ignore them):

    * ``initial_heading`` [rad]: the start heading in the world frame (yaw of the nose from
      world +x, > 0 counter-clockwise seen from above); default uniform in ±180°.
    * ``target_heading`` [rad] (``heading`` task): the target *relative to the start heading*
      (> 0 turn left); default uniform in ± ``heading.target_range_deg``.
    * ``gates`` (``waypoints`` task): 4 gate centres ``[[x, y, z], ...]`` [m] relative to the
      start position in the start heading's frame (x forward, y left, z up) instead of the
      random ones (any other task refuses it).

    The reset ``info`` holds the task targets ``target_*`` (e.g. ``target_heading_rad``,
    ``target_altitude_m``; waypoints: ``target_bearing_rad``, the world bearing of the next
    gate from the true position, and ``target_altitude_m``, its altitude).
    ``info["target_heading_rad"]`` is *absolute*: the world-frame
    heading to reach, start heading + ``target_heading`` wrapped to (−π, π], comparable with
    ``state()["heading_rad"]``.

    ## Arguments
    ``gymnasium.make("AIFM/Heading-v0", render_mode=None, params=None, params_file=None,
    config=None, config_file=None, **overrides)``: ``overrides`` are top-level keys of the
    environment configuration (``max_episode_steps``, ``control_rate_hz``, ``wind``,
    ``sensors``, ``actuator_delay_steps``, ``randomization``, ``initial_perturbation``,
    ``trim_airspeed``, ``start_altitude``, ``tethered``/``cruise``/``heading``/``altitude``/
    ``gust``/``recovery``/``waypoints`` task settings (``waypoints.gnss``: the GNSS-like
    sensor), ``setting``);
    ``params`` and ``params_file`` (TOML or JSON) override vehicle parameters. Unknown keys or
    out-of-range values raise :class:`aifm.ConfigError` naming the key.
    ``aifm.default_config("heading")`` shows every key with its default.

    ``setting="robust"`` (every id): the robust evaluation setting, the same for every
    algorithm and declared once in the core (``aifm_core::registry::Setting``), applied before
    the other overrides: turbulence at least MAV-scale moderate (free flight), domain
    randomisation on (the version's ranges), worst-case sensors within their datasheet ranges
    (v1 onboard sensors: barometer σ 0.25 m (BMP390 ±3 Pa), gyro and accelerometer turn-on
    biases at 2σ, two physics steps of latency; waypoints: the GNSS-like fix's wander and noise
    doubled, 0.22 s latency; v0 and the tethered bed: nominal noise plus a
    1σ bias). ``aifm evaluate --setting robust`` evaluates in it.

    The episode length: ``gymnasium.make(id, max_episode_steps=N)`` (Gymnasium's own keyword,
    which sets its ``TimeLimit`` wrapper) and ``gymnasium.make(id, config={"max_episode_steps":
    N})`` give the same episodes, with ``is_success`` and the metrics on the last step: the
    registered :class:`aifm.envs.wrappers.SyncTimeLimit` passes Gymnasium's limit to the core. If
    both are given, the ``make`` keyword wins unless it equals the registered default.
    ``AifmEnv(task, max_episode_steps=N)`` (no Gymnasium wrappers) sets the core's limit.

    ``metadata["render_fps"]`` is the control rate (one ``render()`` frame per step; 50 by
    default), so video recorders play in real time.  Waypoints frames draw the gates on the top view
    (passed ones light, the next one in the accent colour, later ones outlined) and the bearing
    to the next gate as a dashed line.

    ## Version History
    * v1 (``AIFM/Cruise-v1``, ``AIFM/Heading-v1``, ``AIFM/Tethered-v1``, and the suite's
      ``AIFM/Altitude-v1``, ``AIFM/Gust-v1``, ``AIFM/Recovery-v1``, ``AIFM/Waypoints-v1`` from their
      first version,
      ``docs/tasks.md``; ``version=1``): the
      free-flight observation comes from the onboard sensors and estimator
      (``observation="sensors"``: gyro and accelerometer averaged over the control step,
      Mahony roll/pitch/heading, baro/accelerometer altitude and climb rate, pitot airspeed,
      crank encoder, motor current and battery voltage; no air-velocity vector); servo backlash
      and deadband (``servo``); an action-rate reward term (``action_rate_scale=0.05``); the
      v1 randomisation ranges (``randomization.enabled`` turns them on). Tethered-v1: the bed's
      instruments with their nominal noise. ``observation="state"`` keeps the v0 true-state
      layout (debugging, privileged critics). ``obs_fields`` lists either layout with units
      and σ.
    * v0: never released (kept so earlier runs reproduce): true-state observation, quadratic
      smoothness term, ideal servo. A bare task name means the task's first id (``"heading"``
      is v0, ``"gust"`` v1).
    """

    #: ``render_fps`` is set per instance to the control rate (one frame per ``step``); the
    #: class value is the default rate, 50 Hz.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        task: str = "heading",
        render_mode: str | None = None,
        params: dict[str, Any] | None = None,
        params_file: str | Path | None = None,
        config: dict[str, Any] | None = None,
        config_file: str | Path | None = None,
        **overrides: Any,
    ) -> None:
        overrides = versioned(task, overrides, config)
        task = task_of(task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode={render_mode!r} is not supported: "
                "expected None, 'rgb_array' or 'human'"
            )
        self._init_kwargs: dict[str, Any] = dict(
            task=task,
            render_mode=render_mode,
            params=params,
            params_file=str(params_file) if params_file is not None else None,
            config=config,
            config_file=str(config_file) if config_file is not None else None,
            **overrides,
        )
        over = build_overrides(params, params_file, config, config_file, **overrides)
        self._core = _core.Env(task, to_json(over))
        self.task = task
        self.render_mode = render_mode
        self.obs_fields: list[dict[str, Any]] = self._core.obs_fields()
        low = np.array([f["low"] for f in self.obs_fields], dtype=np.float32)
        high = np.array([f["high"] for f in self.obs_fields], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.reward_terms: list[str] = self._core.term_names()
        self.metric_names: list[str] = self._core.metric_names()
        self.config: dict[str, Any] = json.loads(self._core.config_json())
        trim = self._core.trim_json()
        self.trim: dict[str, Any] | None = json.loads(trim) if trim else None
        # replay log for pickling: rng state before the last reset, its options, actions since
        self._seeded = False  # has the core's stream been seeded by a reset?
        self._log_rng: tuple[Any, str] | None = None
        self._log_options: dict[str, float] = {}
        self._log_actions: list[tuple[float, float]] = []
        self._trail: deque[tuple[float, float, float]] = deque(maxlen=250)
        self._renderer: Any = None
        self._closed = False
        self._set_render_fps()

    def _set_render_fps(self) -> None:
        # one render() frame per control step: a video plays in real time at the control rate
        fps = 1.0 / self._core.control_dt
        self.metadata = dict(
            type(self).metadata, render_fps=int(round(fps)) if abs(fps - round(fps)) < 1e-9 else fps
        )

    @property
    def control_dt(self) -> float:
        """Seconds between two control steps (1 / the control rate)."""
        return float(self._core.control_dt)

    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError("this AifmEnv is closed: make a new environment")

    # ----------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode. ``seed`` (integer in 0..=2**64-1) reseeds the core's stream; None
        continues it, except on the first reset, which then seeds from OS entropy and records
        the seed drawn as ``env.unwrapped.np_random_seed`` (pass it back to replay).
        ``options``: ``initial_heading`` [rad], the start heading in the world frame, and
        ``target_heading`` [rad], the heading task's target *relative to the start heading*
        (> 0 left). The returned info's ``target_*`` entries are absolute
        (``target_heading_rad`` in the world frame, like ``state()["heading_rad"]``). Bad
        arguments raise :class:`aifm.ConfigError` and change nothing."""
        self._check_open()
        if seed is not None:
            seed = check_int("seed", seed, 0, SEED_MAX)
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"options must be a dict or None, got {type(options).__name__}")
        opts = dict(options or {})
        unknown = set(opts) - _RESET_OPTIONS
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {sorted(unknown)}: expected {sorted(_RESET_OPTIONS)}"
            )
        if "gates" in opts and self.task != "waypoints":
            raise ConfigError(
                f"reset option gates is an option of the waypoints task, not of {self.task!r}"
            )
        for k, v in opts.items():
            if k == "gates":
                opts[k] = _check_gates(v)
            else:
                opts[k] = check_real(f"reset option {k}", v, "radians")
        if seed is None and not self._seeded:
            # the first reset without a seed seeds from OS entropy (Gymnasium's convention),
            # recorded as np_random_seed so that reset(seed=env.np_random_seed) replays it
            seed = self._unseeded_seed()
        super().reset(seed=seed)
        # replay log: a seeded reset is replayed from its seed; an unseeded one from the stream
        # state it started from
        if seed is not None:
            self._log_rng = ("seed", str(seed))
        else:
            state = self._core.rng_state()
            self._log_rng = (bytes(state[0]), state[1])
        obs = self._core.reset(
            seed, opts.get("target_heading"), opts.get("initial_heading"), opts.get("gates")
        )
        self._seeded = True
        self._log_options = opts
        self._log_actions = []
        self._trail.clear()
        self._remember()
        return obs, self._reset_info()

    def set_time_limit(self, max_episode_steps: int) -> None:
        """Make the core end its episodes after ``max_episode_steps`` steps (rebuilds the core
        if the limit changes, so call it before the first reset; an episode under way is
        lost). Called by :class:`aifm.envs.wrappers.SyncTimeLimit` so that
        ``gymnasium.make(..., max_episode_steps=N)`` and the core agree and the final step
        carries ``is_success`` and the metrics."""
        n = check_int("max_episode_steps", max_episode_steps, 1, 2**32 - 1)
        if n == self._core.max_episode_steps:
            return
        kw = {k: v for k, v in self._init_kwargs.items() if k not in ("render_mode", "task")}
        kw["max_episode_steps"] = n
        core = _core.Env(self.task, to_json(build_overrides(**kw)))
        self._init_kwargs["max_episode_steps"] = n
        self._core = core
        self.config = json.loads(self._core.config_json())
        self._log_rng, self._log_options, self._log_actions = None, {}, []
        self._seeded = False

    def _unseeded_seed(self) -> int:
        """The seed of a first reset without one: ``np_random_seed`` if it was read before
        (and drawn by this class), else a fresh :func:`draw_seed`."""
        s = self._np_random_seed
        if isinstance(s, int) and 0 <= s <= SEED_MAX:
            return s
        return draw_seed()

    @property
    def np_random_seed(self) -> int:
        """The seed of the env's random stream: the last ``reset(seed=...)``, or for an env
        reset without a seed the one drawn from OS entropy (:func:`draw_seed`), which
        ``reset(seed=...)`` accepts; read before the first reset, it is the seed that reset
        will use. -1 if ``np_random`` was assigned directly (Gymnasium's convention)."""
        if self._np_random_seed is None:
            self._np_random, self._np_random_seed = seeding.np_random(draw_seed())
        return self._np_random_seed

    @property
    def np_random(self) -> np.random.Generator:
        """Gymnasium's generator of the env, seeded with :attr:`np_random_seed` (aifm's own
        randomness is the core's stream, seeded with the same seed)."""
        if self._np_random is None:
            self.np_random_seed  # noqa: B018 (draws the seed and the generator)
        return self._np_random  # type: ignore[return-value]

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._np_random = value
        self._np_random_seed = -1

    def _reset_info(self) -> dict[str, Any]:
        s = self._core.state()
        return {k: v for k, v in s.items() if k.startswith("target_")}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One control step (20 ms at the default 50 Hz) with ``action`` (shape (2,), real;
        values outside [-1, 1] are clipped). A non-finite action (or one too large for
        float32) raises :class:`aifm.ActionError` and changes nothing."""
        self._check_open()
        a = np.asarray(action)
        if a.dtype.kind not in "fiu":
            raise ActionError(f"action dtype {a.dtype} is not a real number type")
        if a.shape != (2,):
            raise ActionError(f"action shape {a.shape} is not (2,)")
        check_action_values(a, lambda i: f"action[{i[0]}]")
        a32 = a.astype(np.float32)
        a0, a1 = float(a32[0]), float(a32[1])
        obs, reward, terminated, truncated, diverged, terms, episode = self._core.step(a0, a1)
        self._log_actions.append((a0, a1))
        info: dict[str, Any] = {
            f"reward_{n}": v for n, v in zip(self.reward_terms, terms, strict=True)
        }
        info["diverged"] = diverged
        if episode is not None:
            success, metrics = episode
            info["is_success"] = success
            info.update(zip(self.metric_names, metrics, strict=True))
        self._remember()
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _remember(self) -> None:
        if self.render_mode is not None:
            p = self._core.state()["position_m"]
            self._trail.append((p[0], p[1], p[2]))

    # ----------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The true vehicle state after the last reset/step, SI units (keys carry the unit).

        World frame: fixed and inertial (flat ground), right-handed, z up; x and y are
        horizontal with y 90° left of x; the origin is on the ground below the start point
        (free flight starts at ``(0, 0, start_altitude)``). Its axes do *not* turn with the
        random start heading: the episode starts with ``heading_rad`` = the start heading.
        The tethered task holds the body at the origin with heading 0 (x into the airflow).

        Keys: ``time_s``; ``position_m`` and ``velocity_m_s`` (world frame);
        ``air_velocity_body_m_s`` (FLU), ``airspeed_m_s``, ``alpha_rad``, ``beta_rad``,
        ``roll_rad`` (> 0 right wing down), ``pitch_rad`` (> 0 nose up), ``heading_rad`` (yaw
        of the nose from world +x, > 0 counter-clockwise seen from above, i.e. nose left, in
        (−π, π]), ``rates_body_rad_s``, ``crank_angle_rad``,
        ``crank_rate_rad_s``, ``frequency_hz``, ``offset_m`` (> 0 toward the right wing),
        ``offset_command_m``, ``throttle`` (the applied, slew-limited ESC duty), ``current_a``
        (winding), ``battery_current_a``, ``battery_voltage_v`` (terminal, with the sag),
        ``state_of_charge`` (0–1), ``battery_power_w``, ``energy_j``,
        ``roll_moment_nm``/``yaw_moment_nm`` (wings), ``wing_angle_right_rad``/``_left_rad``
        (> 0 tip up above the body's lateral axis: the linkage angle q4/q7 plus the root
        dihedral) and each wing's stroke at the current offset ``stroke_bottom_right_rad``,
        ``stroke_top_right_rad``, ``stroke_bottom_left_rad``, ``stroke_top_left_rad`` (the
        env's own linkage), ``cycle_mean`` (filtered signals) and
        the task targets ``target_*`` (absolute: ``target_heading_rad`` is a world-frame
        heading like ``heading_rad``)."""
        return self._core.state()

    def render(self) -> np.ndarray | None:  # type: ignore[override, unused-ignore]  # RenderFrame: a TypeVar
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.task)
        state = self._core.state()
        gates = self._core.gates()
        if gates is not None:  # the waypoint task's overlay: its gates on the top view
            state["gates_m"], state["gates_passed"] = gates
            state["gate_radius_m"] = self.config["waypoints"]["gate_radius_m"]
        frame = self._renderer.draw(state, list(self._trail))
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Release the renderer; afterwards ``reset``/``step`` raise :class:`aifm.ConfigError`
        (closing twice is fine)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._closed = True

    # ------------------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        return {
            "init": self._init_kwargs,
            "rng": self._log_rng,
            "options": self._log_options,
            "actions": list(self._log_actions),
        }

    def __setstate__(self, st: dict[str, Any]) -> None:
        self.__init__(**st["init"])  # type: ignore[misc]
        rng = st["rng"]
        if rng is None:
            return
        opts = st["options"]
        if rng[0] == "seed":
            self._core.reset(
                int(rng[1]),
                opts.get("target_heading"),
                opts.get("initial_heading"),
                opts.get("gates"),
            )
        else:
            self._core.set_rng_state(list(rng[0]), rng[1])
            self._core.reset(
                None, opts.get("target_heading"), opts.get("initial_heading"), opts.get("gates")
            )
        self._log_rng, self._log_options = rng, opts
        self._seeded = True
        if rng[0] == "seed":
            super().reset(seed=int(rng[1]))
        self._remember()
        for a0, a1 in st["actions"]:
            self._core.step(a0, a1)
            self._log_actions.append((a0, a1))
            self._remember()
