"""Rendering: rgb_array frames (shape, content, motion, geometry), speed, human mode, PNG."""

from __future__ import annotations

import itertools
import math
import statistics
import struct
import sys
import time
import types
import warnings
import zlib
from pathlib import Path

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm.viz.examples import example_frames
from aifm.viz.raster import save_png
from aifm.viz.renderer import ACCENT, INK, STROKE, Renderer
from gymnasium.utils.env_checker import check_env

H, W = 360, 480


class _FakePyplot(types.ModuleType):
    """Stand-in for matplotlib.pyplot recording what the human mode does with it."""

    def __init__(self) -> None:
        super().__init__("matplotlib.pyplot")
        self.figures: list[types.SimpleNamespace] = []
        self.images: list[list[np.ndarray]] = []
        self.pauses: list[float] = []
        self.closed: list[int] = []

    def ion(self) -> None:
        pass

    def figure(self, figsize: tuple[float, float], dpi: int) -> types.SimpleNamespace:
        frames: list[np.ndarray] = []
        self.images.append(frames)
        image = types.SimpleNamespace(set_data=frames.append)

        def imshow(frame: np.ndarray, **kw: object) -> types.SimpleNamespace:
            frames.append(frame)
            return image

        axes = types.SimpleNamespace(set_axis_off=lambda: None, imshow=imshow)
        fig = types.SimpleNamespace(
            number=len(self.figures) + 1,
            canvas=types.SimpleNamespace(manager=None),
            add_axes=lambda rect: axes,
            size_px=(figsize[0] * dpi, figsize[1] * dpi),
        )
        self.figures.append(fig)
        return fig

    def fignum_exists(self, num: int) -> bool:
        return num not in self.closed

    def show(self, block: bool = True) -> None:
        pass

    def pause(self, interval: float) -> None:
        self.pauses.append(interval)

    def close(self, fig: types.SimpleNamespace) -> None:
        self.closed.append(fig.number)


@pytest.fixture
def fake_pyplot(monkeypatch: pytest.MonkeyPatch) -> _FakePyplot:
    plt = _FakePyplot()
    mpl = types.ModuleType("matplotlib")
    mpl.pyplot = plt  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "matplotlib", mpl)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", plt)
    return plt


def _n_colours(frame: np.ndarray) -> int:
    return len(np.unique(frame.reshape(-1, 3), axis=0))


def _flight_state(task: str = "heading", steps: int = 0) -> dict:
    env = gym.make(aifm.ENV_IDS[task])
    obs, _ = env.reset(seed=3)
    ctl = aifm.Baseline(env)
    ctl.reset()
    for _ in range(steps):
        obs, *_ = env.step(ctl.act(obs))
    return env.unwrapped.state()


def _interior(frame: np.ndarray, rect: tuple[int, int, int, int]) -> np.ndarray:
    x0, y0, x1, y1 = rect
    return frame[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1]


def _is(region: np.ndarray, colour: np.ndarray) -> np.ndarray:
    return np.all(region == colour, axis=-1)


# ----------------------------------------------------------------------------- env.render()
def test_render_returns_changing_rgb_frames(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frames = [env.render()]
    ctl = aifm.Baseline(env)
    ctl.reset()
    for _ in range(4):
        obs, *_ = env.step(ctl.act(obs))
        frames.append(env.render())
    rear = Renderer(env.unwrapped.task).rear_rect
    for f in frames:
        assert isinstance(f, np.ndarray)
        assert f.dtype == np.uint8
        assert f.shape == (H, W, 3)
        assert _n_colours(f) >= 6  # background, ink, accent, greys, stroke envelope ...
        assert _is(f, ACCENT).any()  # the target is always drawn
    for a, b in itertools.pairwise(frames):
        assert not np.array_equal(a, b)
        # the wings flap: the rear view itself changes from step to step
        assert (_interior(a, rear) != _interior(b, rear)).any(axis=-1).sum() > 50
    env.close()


def test_env_checker_accepts_rendering(env_id: str, fake_pyplot: _FakePyplot) -> None:
    # check_env also makes the env in every declared render mode, "human" included
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_render_without_mode_warns_and_returns_none() -> None:
    env = gym.make("AIFM/Cruise-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# ------------------------------------------------------------------------------ geometry
def _wing_tip_rows(frame: np.ndarray, r: Renderer) -> tuple[float, float]:
    """Rows of the leftmost and rightmost ink pixels of the rear view (the wing tips), the
    text rows at its top and bottom left out."""
    ink = _is(_interior(frame, r.rear_rect), INK)
    ink[:14] = False
    ink[-14:] = False
    cols = np.nonzero(ink.any(axis=0))[0]
    left, right = cols.min(), cols.max()
    return float(np.nonzero(ink[:, left])[0].mean()), float(np.nonzero(ink[:, right])[0].mean())


@pytest.mark.parametrize("task", ["heading", "cruise"])
def test_rear_view_rolls_with_the_bank_angle(task: str) -> None:
    r = Renderer(task)
    base = _flight_state(task)
    mid = (base["stroke_bottom_right_rad"] + base["stroke_top_right_rad"]) / 2
    base.update(wing_angle_right_rad=mid, wing_angle_left_rad=mid)  # mid-stroke, symmetric

    def tips(roll_deg: float) -> tuple[float, float]:
        return _wing_tip_rows(r.draw({**base, "roll_rad": math.radians(roll_deg)}, []), r)

    left, right = tips(0.0)
    assert abs(left - right) <= 1.0  # level: both tips on one row
    left, right = tips(30.0)  # right wing down: its tip lower in the picture (larger row)
    assert right > left + 20
    left, right = tips(-30.0)
    assert left > right + 20


def test_rear_view_draws_the_wing_angles_of_the_state() -> None:
    r = Renderer("heading")
    base = {**_flight_state(), "roll_rad": 0.0}
    top = {f"wing_angle_{s}_rad": base[f"stroke_top_{s}_rad"] for s in ("right", "left")}
    bottom = {f"wing_angle_{s}_rad": base[f"stroke_bottom_{s}_rad"] for s in ("right", "left")}
    up = _wing_tip_rows(r.draw({**base, **top}, []), r)
    down = _wing_tip_rows(r.draw({**base, **bottom}, []), r)
    assert up[0] < down[0] - 20 and up[1] < down[1] - 20


def _tethered_state_at_offset(command: float) -> dict:
    """The tethered bed's state after 1 s at a constant gearbox offset command."""
    env = gym.make(aifm.ENV_IDS["tethered"])
    env.reset(seed=3)
    for _ in range(50):
        env.step(np.array([command, 0.6], dtype=np.float32))
    return env.unwrapped.state()


def test_gearbox_offset_enlarges_the_right_stroke() -> None:
    """The strokes come from the core's linkage at the state's offset (the renderer had its
    own approximate kinematics, wrong once the linkage parameters were overridden)."""
    r = Renderer("tethered")
    for command, bigger in ((0.8, "right"), (-0.8, "left")):
        state = _tethered_state_at_offset(command)
        right = state["stroke_top_right_rad"] - state["stroke_bottom_right_rad"]
        left = state["stroke_top_left_rad"] - state["stroke_bottom_left_rad"]
        assert (right > left) == (bigger == "right")
        env_ = _is(_interior(r.draw(state, []), r.rear_rect), STROKE)
        half = env_.shape[1] // 2
        n_left, n_right = env_[:, :half].sum(), env_[:, half:].sum()
        if bigger == "right":
            assert n_right > 1.3 * n_left
        else:
            assert n_left > 1.3 * n_right


@pytest.mark.parametrize("heading_deg", [0.0, 60.0, 135.0, -100.0, 170.0, -35.0])
def test_map_arrow_and_target_point_along_their_headings(heading_deg: float) -> None:
    r = Renderer("heading")
    assert r.map_rect is not None
    target_deg = heading_deg + 90.0
    state = {
        **_flight_state(),
        "heading_rad": math.radians(heading_deg),
        "target_heading_rad": math.radians(target_deg),
    }
    m = _interior(r.draw(state, []), r.map_rect)  # no trail: the vehicle is at the centre
    cy, cx = (m.shape[0] - 1) / 2, (m.shape[1] - 1) / 2

    def farthest_angle(mask: np.ndarray, radius: float) -> float:
        ys, xs = np.nonzero(mask)
        d = np.hypot(xs - cx, ys - cy)
        keep = d <= radius
        i = np.argmax(np.where(keep, d, -1.0))
        return math.degrees(math.atan2(-(ys[i] - cy), xs[i] - cx))  # image y points down

    def close(a: float, b: float, tol: float) -> bool:
        return abs((a - b + 180.0) % 360.0 - 180.0) <= tol

    assert close(farthest_angle(_is(m, INK), 18.0), heading_deg, 10.0)  # vehicle nose
    assert close(farthest_angle(_is(m, ACCENT), 1e9), target_deg, 8.0)  # target arrow tip


def test_draw_accepts_odd_sizes_and_non_finite_values() -> None:
    state = _flight_state()
    bad = {**state, "roll_rad": float("nan"), "position_m": [float("inf"), 0.0, float("nan")]}
    for task in aifm.TASKS:
        for w, h in ((320, 240), (481, 361), (960, 720)):
            frame = Renderer(task, w, h).draw(bad, [(float("nan"), 0.0, 0.0), (1.0, 2.0, 3.0)])
            assert frame.shape == (h, w, 3) and frame.dtype == np.uint8
    with pytest.raises(aifm.ConfigError):
        Renderer("hover")
    with pytest.raises(aifm.ConfigError):
        Renderer("heading", 100, 80)


# ------------------------------------------------------------------------------ speed
def test_draw_time_per_frame(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    ctl = aifm.Baseline(env)
    ctl.reset()
    base = env.unwrapped
    r = Renderer(base.task)
    times = []
    for _ in range(20):
        obs, *_ = env.step(ctl.act(obs))
        state, trail = base.state(), list(base._trail)
        t0 = time.perf_counter()
        r.draw(state, trail)
        times.append(time.perf_counter() - t0)
    assert statistics.median(times) <= 0.020  # loose for CI; about 1 ms on a desktop core


# -------------------------------------------------------------------------- human mode
def test_human_mode_updates_one_window_in_place(fake_pyplot: _FakePyplot) -> None:
    env = gym.make("AIFM/Heading-v0", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    for _ in range(3):
        _obs, *_ = env.step(env.action_space.sample())  # step renders in human mode
    assert len(fake_pyplot.figures) == 1
    assert fake_pyplot.figures[0].size_px == (W, H)
    frames = fake_pyplot.images[0]
    assert len(frames) == 4 and all(f.shape == (H, W, 3) for f in frames)
    assert fake_pyplot.pauses == [0.001] * 4
    env.close()
    assert fake_pyplot.closed == [1]


def test_human_mode_without_matplotlib_names_the_plot_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    env = gym.make("AIFM/Heading-v0", render_mode="human")
    env.reset(seed=0)
    with pytest.raises(aifm.MissingDependency, match=r"'plot' extra.*missing: matplotlib"):
        env.render()
    env.close()


# --------------------------------------------------------------------------------- PNG
def _read_png(path: Path) -> np.ndarray:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    i, idat, size = 8, b"", (0, 0)
    while i < len(data):
        (n,) = struct.unpack(">I", data[i : i + 4])
        tag, body = data[i + 4 : i + 8], data[i + 8 : i + 8 + n]
        (crc,) = struct.unpack(">I", data[i + 8 + n : i + 12 + n])
        assert crc == zlib.crc32(tag + body) & 0xFFFFFFFF
        if tag == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert (depth, colour) == (8, 2)
            size = (h, w)
        elif tag == b"IDAT":
            idat += body
        i += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(size[0], 1 + size[1] * 3)
    assert (raw[:, 0] == 0).all()  # filter type "none" on every row
    return raw[:, 1:].reshape(size[0], size[1], 3)


def test_save_png_round_trips(tmp_path: Path) -> None:
    frame = Renderer("heading").draw(_flight_state(steps=30), [(0.0, 0.0, 20.0)])
    save_png(tmp_path / "f.png", frame)
    np.testing.assert_array_equal(_read_png(tmp_path / "f.png"), frame)


def testexample_frames(tmp_path: Path) -> None:
    paths = example_frames(tmp_path)
    assert sorted(p.name for p in paths) == [
        "frame_altitude.png",
        "frame_cruise.png",
        "frame_gust.png",
        "frame_heading.png",
        "frame_recovery.png",
        "frame_tethered.png",
        "frame_waypoints.png",
    ]
    for p in paths:
        img = _read_png(p)
        assert img.shape == (H, W, 3) and _n_colours(img) >= 6


def test_the_waypoints_frame_draws_its_gates_on_the_top_view() -> None:
    env = gym.make("AIFM/Waypoints-v1", render_mode="rgb_array")
    env.reset(seed=0)
    u = env.unwrapped
    gates, passed = u._core.gates()
    assert len(gates) == 4 and passed == 0
    assert gym.make("AIFM/Heading-v1").unwrapped._core.gates() is None
    frame = env.render()
    # the same state without the overlay's keys: the gates are what differs
    bare = Renderer("waypoints").draw(u._core.state(), list(u._trail))
    assert frame.shape == bare.shape
    diff = (frame != bare).any(axis=2)
    assert diff.sum() > 50, "the gates are drawn"
    # the next gate in the accent colour
    assert (frame[diff] == ACCENT).all(axis=1).any()
    env.close()
