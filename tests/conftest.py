import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402

#: The small demo + report on the default scene that the end-to-end test and the browser
#: test both read (one run for the session: the demo and the report are deterministic).
#: (On the distant rung: the default, the device for this board, is test_demo_device_rung's.)
SMALL_DEMO = ["demo", "--res", "32", "--spp", "16", "--optical-spp", "64", "--series-spp", "256", "--m", "30",
              "--delta", "20", "--rung", "distant", "--quiet"]
SMALL_REPORT = ["report", "--fs-max", "3", "--pca-max", "3", "--nmf-max", "2", "--quiet"]


@pytest.fixture(scope="session")
def small_demo(tmp_path_factory):
    """Folder with ``catadioptric demo`` then ``catadioptric report`` of the default scene at
    small settings: ``demo_summary.json`` is the demo's summary, ``summary.json`` the
    report's; the console output of both under ``"stderr"``."""
    out = tmp_path_factory.mktemp("small_demo") / "demo"
    logs = {}
    from clirun import run_cli
    for cmd in (SMALL_DEMO, SMALL_REPORT):
        r = run_cli(cmd[0], "--out", out, *cmd[1:])  # in this process
        assert r.returncode == 0, r.stderr
        logs[cmd[0]] = r.stderr
    return out
