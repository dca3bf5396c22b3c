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


#: The slowest files, slowest first (seconds per file, setup included, on two workers with a
#: warm kernel cache, AMD EPYC 2 cores, ``pytest -n 2 --dist loadfile --durations=0``,
#: 2026-12-24): test_device_route 113 (one test: the device route as the README writes it),
#: test_sweep 96 (Ray's processes starting under the other worker's load; mostly waiting),
#: test_route 49, test_device_rung 42, test_transport_per_cap 39, test_stability 31,
#: test_cli 26, test_report_browser 25, test_design_instances 23, test_interrupts 22; of
#: 570 s in all. With ``--dist loadfile`` a worker takes the next file when it is free, so
#: running the long files first (longest-processing-time first) keeps one long file from
#: starting last and running alone. The order changes no test's result: each file's tests
#: keep their order.
SLOW_FIRST = ("test_device_route.py", "test_sweep.py", "test_route.py", "test_device_rung.py",
              "test_transport_per_cap.py", "test_stability.py", "test_cli.py",
              "test_report_browser.py", "test_design_instances.py", "test_interrupts.py")


def pytest_collection_modifyitems(items):
    rank = {name: k for k, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(SLOW_FIRST)))  # stable

