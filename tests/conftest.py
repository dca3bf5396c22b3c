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


#: The slowest files, slowest first (seconds per file on two workers, AMD EPYC 2 cores,
#: ``pytest -n 2 --dist loadfile --durations=0``): test_sweep ≈ 160 (Ray's processes
#: starting under the other worker's load; mostly waiting), test_device_rung 51,
#: test_stability 42, test_series 28, test_interrupts 25, test_scenes 24, test_cli 23. With
#: ``--dist loadfile`` a worker takes the next file when it is free, so running the long
#: files first (longest-processing-time first) keeps one long file from starting last and
#: running alone. The order changes no test's result: each file's tests keep their order.
SLOW_FIRST = ("test_sweep.py", "test_device_rung.py",
              "test_stability.py", "test_series.py", "test_interrupts.py", "test_scenes.py",
              "test_cli.py")


def pytest_collection_modifyitems(items):
    rank = {name: k for k, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(SLOW_FIRST)))  # stable

