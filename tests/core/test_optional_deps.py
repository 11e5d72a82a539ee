"""Optional extras stay optional: the core package never imports Ray or RLlib."""

from __future__ import annotations

import subprocess
import sys


def test_aifm_does_not_import_ray() -> None:
    code = (
        "import sys, aifm, aifm.vector, aifm.sb3, aifm.evaluate, aifm.train, aifm.shm, aifm.cli\n"
        "aifm.cli.build_parser()\n"
        "bad = sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.'))\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


def test_aifm_and_its_command_line_need_only_numpy_and_gymnasium() -> None:
    # the training back end imports SB3 and torch at its top: the CLI reaches it per command
    code = (
        "import sys, aifm, aifm.cli, aifm.evaluation\n"
        "aifm.cli.build_parser()\n"
        "heavy = ('ray', 'stable_baselines3', 'torch', 'matplotlib')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
