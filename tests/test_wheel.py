"""The wheel as a user without Rust meets it (``make test-wheel``; ``$AIFM_WHEEL`` names it).

It is installed with no extras into a fresh venv whose ``PATH`` has no ``cargo``/``rustc``,
run from a folder outside the checkout: every env id makes and steps, the native vector env
and an ``ShmVectorEnv`` with 2 workers step (the workers are the ``aifm-server`` binary the
wheel ships in ``aifm/bin/``: not ``target/``, not ``PATH``, not ``python -m aifm.shm
worker``), ``aifm evaluate --controller pid`` writes its report, every command that needs an
extra says which one, and ``auditwheel`` gives the wheel (server included) a manylinux tag.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

WHEEL = os.environ.get("AIFM_WHEEL")
pytestmark = pytest.mark.skipif(not WHEEL, reason="set AIFM_WHEEL (make test-wheel)")

MANYLINUX = "manylinux_2_28_x86_64"
SERVER = "aifm/bin/aifm-server"


def _no_rust_path(venv: Path) -> str:
    """PATH: the venv's bin/ and the system's directories without cargo or rustc."""
    dirs = [str(venv / "bin")]
    for d in os.environ.get("PATH", "").split(os.pathsep):
        if d and not any((Path(d) / t).exists() for t in ("cargo", "rustc")):
            dirs.append(d)
    return os.pathsep.join(dirs)


@pytest.fixture(scope="module")
def user(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """A fresh venv with the wheel and nothing else of aifm's extras, and its environment."""
    root = tmp_path_factory.mktemp("wheel_user")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    uv = shutil.which("uv", path=str(Path(sys.executable).parent)) or shutil.which("uv")
    assert uv, "uv is needed to install the wheel (it is in every make venv)"
    subprocess.run(
        [uv, "pip", "install", "-q", "--python", str(venv / "bin" / "python"), str(WHEEL)],
        check=True,
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AIFM_", "CARGO", "RUST"))}
    env.pop("VIRTUAL_ENV", None)
    env.pop("PYTHONPATH", None)
    env["PATH"] = _no_rust_path(venv)
    env["MPLBACKEND"] = "Agg"
    work = root / "work"
    work.mkdir()
    return {"venv": venv, "env": env, "cwd": work}


def _run(user: dict[str, object], *args: str, ok: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(
        list(args), env=user["env"], cwd=user["cwd"], capture_output=True, text=True,
        timeout=600, check=False,
    )  # fmt: skip
    if ok:
        assert r.returncode == 0, f"{args}: {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


def _py(user: dict[str, object], code: str) -> str:
    return _run(user, str(Path(str(user["venv"])) / "bin" / "python"), "-c", code).stdout


def test_no_rust_toolchain_on_the_users_path(user: dict[str, object]) -> None:
    path = str(user["env"]["PATH"])  # type: ignore[index]
    assert shutil.which("cargo", path=path) is None and shutil.which("rustc", path=path) is None


def test_wheel_is_abi3_manylinux_and_ships_an_executable_server() -> None:
    name = Path(str(WHEEL)).name
    assert "-cp311-abi3-" in name and name.endswith(f"{MANYLINUX}.whl"), name
    with zipfile.ZipFile(str(WHEEL)) as z:
        info = z.getinfo(SERVER)
        assert (info.external_attr >> 16) & 0o111, f"{SERVER} is not executable in the wheel"
        assert z.read(SERVER)[:4] == b"\x7fELF"


def test_auditwheel_gives_the_wheel_and_its_server_a_manylinux_tag() -> None:
    """The auditwheel check reads every ELF file of the wheel, the server binary too: a binary
    linked against the build machine's newer glibc (2.35 here) would lower the tag."""
    exe = shutil.which("auditwheel", path=str(Path(sys.executable).parent))
    assert exe, "auditwheel is in the dev extra"
    r = subprocess.run([exe, "show", str(WHEEL)], capture_output=True, text=True, check=True)
    text = " ".join(r.stdout.split())
    assert f'consistent with the following platform tag: "{MANYLINUX}"' in text, r.stdout


def test_every_env_id_makes_and_steps_from_the_installed_wheel(user: dict[str, object]) -> None:
    out = _py(
        user,
        "import json, gymnasium as gym, aifm\n"
        "res = {'file': aifm.__file__}\n"
        "from aifm.envs.registry import ENV_SPECS\n"
        "for eid in ENV_SPECS:\n"
        "    env = gym.make(eid)\n"
        "    obs, _ = env.reset(seed=0)\n"
        "    obs, r, term, trunc, _ = env.step(env.action_space.sample())\n"
        "    res[eid] = [len(obs), float(r)]\n"
        "    env.close()\n"
        "print(json.dumps(res))\n",
    )
    res = json.loads(out)
    assert Path(res.pop("file")).is_relative_to(Path(str(user["venv"])))
    # every registered id, as the source tree's registry has them (v0, v1 and the suite's)
    from aifm.envs.registry import ENV_SPECS

    assert set(res) == set(ENV_SPECS) and len(res) == 10
    assert all(n > 0 for n, _ in res.values())


def test_native_and_shm_vector_envs_step_with_the_bundled_server(user: dict[str, object]) -> None:
    """The shm envs' workers are the wheel's aifm-server (their /proc/PID/exe), and they give
    the native vector env's bits."""
    out = _py(
        user,
        "import json, os, gymnasium as gym, numpy as np, aifm, aifm.shm\n"
        "from aifm.shm import ShmVectorEnv\n"
        "acts = np.tile(np.array([[0.3, 0.1]], np.float32), (4, 1))\n"
        "native = gym.make_vec('AIFM/Heading-v0', num_envs=4)\n"
        "a, _ = native.reset(seed=7)\n"
        "a2 = native.step(acts)[0]\n"
        "shm = ShmVectorEnv('AIFM/Heading-v0', num_envs=4, workers=2)\n"
        "try:\n"
        "    b, _ = shm.reset(seed=7)\n"
        "    b2 = shm.step(acts)[0]\n"
        "    exes = [os.readlink(f'/proc/{p}/exe') for p in shm._batch.launcher.pids]\n"
        "finally:\n"
        "    shm.close()\n"
        "print(json.dumps({'cmd': aifm.shm.server_command(),\n"
        "    'bundled': str(aifm.shm.bundled_server()), 'exes': exes,\n"
        "    'same': bool(np.array_equal(a, b) and np.array_equal(a2, b2)),\n"
        "    'native': type(native).__name__}))\n",
    )
    res = json.loads(out)
    bundled = Path(res["bundled"])
    assert bundled.is_relative_to(Path(str(user["venv"]))) and bundled.parts[-3:] == (
        "aifm", "bin", "aifm-server",
    )  # fmt: skip
    assert res["cmd"] == [str(bundled)]
    assert len(res["exes"]) == 2 and all(Path(e) == bundled for e in res["exes"]), res["exes"]
    assert res["same"], "the shm workers did not give the native vector env's observations"
    assert res["native"] == "AifmVectorEnv"


def test_evaluate_pid_writes_its_report_without_extras(user: dict[str, object]) -> None:
    aifm = str(Path(str(user["venv"])) / "bin" / "aifm")
    r = _run(
        user, aifm, "evaluate", "--controller", "pid", "--env", "AIFM/Heading-v0",
        "--episodes", "2", "--out", "eval",
    )  # fmt: skip
    rep = json.loads((Path(str(user["cwd"])) / "eval" / "evaluation.json").read_text())
    assert rep["summary"]["pid"]["episodes"] == 2
    assert (
        "aifm evaluate (plots, GIF) needs the 'plot' extra: pip install 'aifm[plot]' "
        "(missing: matplotlib)" in r.stdout
    ), r.stdout


TRAIN_MISSING = "stable-baselines3, pyyaml, tqdm, rich, tensorboard, matplotlib"
RAY_MISSING = "ray, torch, stable-baselines3, pyyaml, tqdm"
EXPORT_MISSING = "onnx, onnxruntime, safetensors, minari, stable-baselines3, pyyaml"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["train", "--timesteps", "64"],
         "aifm train needs the 'train' extra: pip install 'aifm[train]' "
         f"(missing: {TRAIN_MISSING})"),
        (["benchmark", "--env", "AIFM/Recovery-v1", "--out", "bench"],
         "aifm benchmark needs the 'train' extra: pip install 'aifm[train]' "
         f"(missing: {TRAIN_MISSING})"),
        (["lint-configs", "cfg.yml"],
         "aifm lint-configs needs the 'train' extra: pip install 'aifm[train]' "
         f"(missing: {TRAIN_MISSING})"),
        (["evaluate", "run"],
         "aifm evaluate of the stable-baselines3 run run needs the 'sb3' extra: "
         "pip install 'aifm[sb3]' (missing: stable-baselines3)"),
        (["evaluate", "--controller", "pid", "--env", "AIFM/Heading-v0", "--ray"],
         f"aifm.ray needs the 'ray' extra: pip install 'aifm[ray]' (missing: {RAY_MISSING})"),
        (["evaluate", "--onnx", "policy.onnx"],
         "aifm evaluate --onnx needs the 'export' extra: pip install 'aifm[export]' "
         f"(missing: {EXPORT_MISSING})"),
        (["export", "run", "--out", "policy.onnx"],
         "aifm export needs the 'export' extra: pip install 'aifm[export]' "
         f"(missing: {EXPORT_MISSING})"),
        (["record", "--controller", "pid", "--env", "AIFM/Heading-v0", "--out",
          "aifm/heading-pid-v0"],
         "aifm record needs the 'export' extra: pip install 'aifm[export]' "
         f"(missing: {EXPORT_MISSING})"),
        (["rllib"],
         f"aifm rllib needs the 'ray' extra: pip install 'aifm[ray]' (missing: {RAY_MISSING})"),
        (["sim", "tethered", "--out", "tethered"],
         "aifm sim tethered (figure7.png) needs the 'plot' extra: pip install 'aifm[plot]' "
         "(missing: matplotlib)"),
    ],
    ids=["train", "benchmark", "lint-configs", "evaluate-run", "evaluate-ray", "evaluate-onnx",
         "export", "record", "rllib", "sim"],
)  # fmt: skip
def test_each_command_names_the_extra_it_needs(
    user: dict[str, object], args: list[str], message: str
) -> None:
    cwd = Path(str(user["cwd"]))
    (cwd / "run").mkdir(exist_ok=True)
    (cwd / "cfg.yml").write_text("AIFM/Heading-v0:\n  n_envs: 2\n")
    r = _run(user, str(Path(str(user["venv"])) / "bin" / "aifm"), *args, ok=False)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert r.stderr.strip().splitlines()[-1] == f"aifm: error: {message}", r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("code", "message"),
    [
        ("import aifm.sb3",
         "aifm.sb3 needs the 'sb3' extra: pip install 'aifm[sb3]' (missing: stable-baselines3)"),
        ("import aifm.ray",
         f"aifm.ray needs the 'ray' extra: pip install 'aifm[ray]' (missing: {RAY_MISSING})"),
        ("import gymnasium as gym, aifm\n"
         "env = gym.make('AIFM/Heading-v0', render_mode='human'); env.reset(seed=0)\n"
         "env.render()",
         "render_mode='human' (or use 'rgb_array' for the frames) needs the 'plot' extra: "
         "pip install 'aifm[plot]' (missing: matplotlib)"),
    ],
    ids=["aifm.sb3", "aifm.ray", "render-human"],
)  # fmt: skip
def test_each_module_names_the_extra_it_needs(
    user: dict[str, object], code: str, message: str
) -> None:
    wrapped = (
        "import aifm\n"
        "try:\n" + "".join(f"    {line}\n" for line in code.splitlines()) +
        "except aifm.AifmError as e:\n"
        "    assert isinstance(e, ImportError), type(e)\n"
        "    print(type(e).__name__, e)\n"
    )  # fmt: skip
    out = _py(user, wrapped)
    assert out.strip() == f"MissingDependency {message}", out
