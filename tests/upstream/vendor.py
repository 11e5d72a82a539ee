"""Regenerate the vendored upstream test files from git checkouts of the upstream repositories.

    python tests/upstream/vendor.py SB3_GIT_DIR GYMNASIUM_GIT_DIR

Each file is copied byte for byte from ``git show COMMIT:PATH``, behind a header naming the
repository, path, commit and licence; the only edits are the substitutions listed in ``FILES``
(imports of the env factories and the env ids they are asked for), each of which must match.
``tests/upstream/README.md`` lists the same table for readers.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent

SB3 = ("DLR-RM/stable-baselines3", "e05d2dbe6eda0acd0ef2e316e3e4065677add3eb", "2.9.0a4 (main)")
GYM = ("Farama-Foundation/Gymnasium", "a923da5d4415a1aa5195d99341069da5e16deed7", "v1.2.2")

# the factories import, put after the upstream imports of a file
F_SB3 = "from _aifm_factories import AIFM_ID, DummyVecEnv, SubprocVecEnv, make_vec_env  # aifm\n"
F_GYM = "from _aifm_factories import AIFM_ID, AsyncVectorEnv, SyncVectorEnv, make_env  # aifm\n"

#: (repo, upstream path, vendored path, [(old, new, count), ...])
FILES: list[tuple[tuple[str, str, str], str, str, list[tuple[str, str, int]]]] = [
    (SB3, "tests/test_vec_envs.py", "sb3/test_vec_envs.py", [
        ("from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecFrameStack,"
         " VecNormalize, VecVideoRecorder\n",
         "from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize,"
         " VecVideoRecorder\n" + F_SB3, 1),
        ("from stable_baselines3.common.env_util import make_vec_env\n", "", 1),
        ('make_vec_env("Pendulum-v1"', "make_vec_env(AIFM_ID", 2),
        # the env factories of test_vecenv_wrapper_getattr, test_vec_env_is_wrapped,
        # test_vec_seeding and test_vec_deterministic: their assertions are about the VecEnv
        ("        return CustomGymEnv(spaces.Box(low=np.zeros(2), high=np.ones(2)))\n",
         "        return gym.make(AIFM_ID)\n", 3),
        ("        env = CustomGymEnv(gym.spaces.Box(low=np.zeros(2), high=np.ones(2)))\n",
         "        env = gym.make(AIFM_ID)\n", 1),
    ]),
    (SB3, "tests/test_vec_normalize.py", "sb3/test_vec_normalize.py", [
        ('ENV_ID = "Pendulum-v1"', "ENV_ID = AIFM_ID", 1),
        ("    DummyVecEnv,\n", "", 1),
        ("\nfrom stable_baselines3.common.vec_env import (",
         "\n" + F_SB3 + "from stable_baselines3.common.vec_env import (", 1),
    ]),
    (SB3, "tests/test_vec_check_nan.py", "sb3/test_vec_check_nan.py", [
        ("from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan\n",
         "from stable_baselines3.common.vec_env import VecCheckNan\n" + F_SB3, 1),
    ]),
    (SB3, "tests/test_vec_monitor.py", "sb3/test_vec_monitor.py", [
        ("from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize\n",
         "from stable_baselines3.common.vec_env import VecMonitor, VecNormalize\n" + F_SB3, 1),
        ('gym.make("CartPole-v1")', "gym.make(AIFM_ID)", 5),
        ("lambda: BitFlippingEnv()", "lambda: gym.make(AIFM_ID)", 1),
    ]),
    (GYM, "tests/vector/test_vector_env.py", "gymnasium/test_vector_env.py", [
        ("from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv\n", "", 1),
        ("from tests.spaces.utils import TESTING_SPACES, TESTING_SPACES_IDS\n"
         "from tests.testing_env import GenericTestEnv\n"
         "from tests.vector.testing_utils import make_env\n",
         "from gymnasium.vector import SyncVectorEnv as GymSyncVectorEnv  # aifm: the reference\n"
         "from _aifm_factories import TESTING_SPACES, TESTING_SPACES_IDS, GenericTestEnv  # aifm\n"
         + F_GYM, 1),
        ('"CartPole-v1"', "AIFM_ID", 5),
        # the reference of test_vector_env_equal: Gymnasium's own SyncVectorEnv over AifmEnv
        ("    sync_env = SyncVectorEnv(env_fns, autoreset_mode=autoreset_mode)",
         "    sync_env = GymSyncVectorEnv(env_fns, autoreset_mode=autoreset_mode)", 1),
    ]),
    (GYM, "tests/vector/test_sync_vector_env.py", "gymnasium/test_sync_vector_env.py", [
        ("from gymnasium.vector import SyncVectorEnv\n", "", 1),
        ("from tests.envs.utils import all_testing_env_specs\n"
         "from tests.vector.testing_utils import (\n"
         "    CustomSpace,\n"
         "    assert_rng_equal,\n"
         "    make_custom_space_env,\n"
         "    make_env,\n"
         ")\n",
         "from _aifm_factories import (  # aifm\n"
         "    AIFM_ID,\n"
         "    CustomSpace,\n"
         "    SyncVectorEnv,\n"
         "    all_testing_env_specs,\n"
         "    assert_rng_equal,\n"
         "    make_custom_space_env,\n"
         "    make_env,\n"
         ")\n", 1),
        ('"CartPole-v1"', "AIFM_ID", 6),
    ]),
    (GYM, "tests/wrappers/vector/test_record_episode_statistics.py",
     "gymnasium/test_record_episode_statistics.py", [
        ("from gymnasium.vector import VectorEnv\n",
         "from gymnasium.vector import VectorEnv\n"
         "from _aifm_factories import AIFM_ID, aifm_make_vec  # aifm\n", 1),
        ('env_id="CartPole-v1"', "env_id=AIFM_ID", 1),
        ("        gym.make_vec(id=env_id, num_envs=num_envs, vectorization_mode=\"sync\"),\n",
         "        aifm_make_vec(id=env_id, num_envs=num_envs),\n", 1),
    ]),
    (GYM, "tests/wrappers/vector/test_vector_wrappers.py",
     "gymnasium/test_vector_wrappers.py", [
        ("from tests.testing_env import GenericTestEnv\n",
         "from _aifm_factories import AIFM_ID, GenericTestEnv, aifm_make_vec  # aifm\n", 1),
        ('("CartPole-v1"', "(AIFM_ID", 6),
        ('"CartPole-v1",\n            "RescaleObservation"',
         'AIFM_ID,\n            "RescaleObservation"', 1),
        ('("MountainCarContinuous-v0"', "(AIFM_ID", 1),
        ('"MountainCarContinuous-v0",\n            "RescaleAction"',
         'AIFM_ID,\n            "RescaleAction"', 1),
        ("    wrapper_vector_env: VectorEnv = vector_wrapper(\n"
         "        gym.make_vec(\n"
         "            id=env_id, num_envs=num_envs, vectorization_mode=vectorization_mode\n"
         "        ),\n",
         "    wrapper_vector_env: VectorEnv = vector_wrapper(\n"
         "        aifm_make_vec(id=env_id, num_envs=num_envs),\n", 1),
    ]),
]  # fmt: skip


def header(repo: tuple[str, str, str], path: str) -> str:
    name, commit, release = repo
    return (
        f"# Vendored from https://github.com/{name} ({release}), {path} at commit {commit}.\n"
        "# MIT License: see LICENSE next to this file (the upstream licence, kept unchanged).\n"
        "# Assertions unchanged; only the env factories are aifm's (tests/upstream/vendor.py\n"
        "# lists every edit; tests/upstream/conftest.py the tests skipped and why).\n"
        "# ruff: noqa\n"
    )


def main(sb3_git: str, gym_git: str) -> None:
    dirs = {SB3[0]: sb3_git, GYM[0]: gym_git}
    for repo, path, dest, subs in FILES:
        text = subprocess.run(
            ["git", f"--git-dir={dirs[repo[0]]}", "show", f"{repo[1]}:{path}"],
            check=True, capture_output=True, text=True,
        ).stdout  # fmt: skip
        for old, new, count in subs:
            found = text.count(old)
            if found != count:
                sys.exit(f"{dest}: {old!r} found {found} times, expected {count}")
            text = text.replace(old, new)
        out = HERE / dest
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(header(repo, path) + text)
    for repo, sub in ((SB3, "sb3"), (GYM, "gymnasium")):
        lic = subprocess.run(
            ["git", f"--git-dir={dirs[repo[0]]}", "show", f"{repo[1]}:LICENSE"],
            check=True, capture_output=True, text=True,
        ).stdout  # fmt: skip
        (HERE / sub / "LICENSE").write_text(lic)


if __name__ == "__main__":
    main(*sys.argv[1:3])
