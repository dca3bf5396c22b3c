import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


import subprocess  # noqa: E402

import pytest  # noqa: E402

#: The small demo + report on the default scene that the end-to-end test and the browser
#: test both read (one run for the session: the demo and the report are deterministic).
SMALL_DEMO = ["demo", "--res", "32", "--spp", "16", "--optical-spp", "64", "--series-spp", "256", "--m", "30",
              "--delta", "20", "--quiet"]
SMALL_REPORT = ["report", "--fs-max", "3", "--pca-max", "3", "--nmf-max", "2", "--quiet"]


@pytest.fixture(scope="session")
def small_demo(tmp_path_factory):
    """Folder with ``catadioptric demo`` then ``catadioptric report`` of the default scene at
    small settings: ``demo_summary.json`` is the demo's summary, ``summary.json`` the
    report's; the console output of both under ``"stderr"``."""
    out = tmp_path_factory.mktemp("small_demo") / "demo"
    logs = {}
    for cmd in (SMALL_DEMO, SMALL_REPORT):
        r = subprocess.run([sys.executable, "-m", "catadioptric.cli", cmd[0], "--out", str(out),
                            *cmd[1:]], cwd=ROOT, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr
        logs[cmd[0]] = r.stderr
    return out
