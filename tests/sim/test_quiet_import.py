"""PyBullet's build banner does not reach the user's terminal."""

import subprocess
import sys


def test_importing_the_simulator_prints_nothing():
    out = subprocess.run(
        [sys.executable, "-c", "import gpmpc.sim.pybullet_ as m; m.p.connect(m.p.DIRECT)"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "build time" not in out.stdout + out.stderr
    raw = subprocess.run([sys.executable, "-c", "import pybullet"], capture_output=True, text=True, timeout=120)
    assert "build time" in raw.stdout + raw.stderr  # the banner this guards against still exists upstream
