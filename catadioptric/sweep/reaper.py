"""The embedded Ray cluster's reaper, run as a script (``python reaper.py DRIVER_PID MARKER``,
started by :func:`.engine.ray_cluster` before Ray): once the driver is gone — also after
SIGKILL — it kills every process that descended from it or carries the marker in its
environment (Linux /proc). Standard library only, so that it starts at once."""
import os, signal, sys, time
driver, marker, me = int(sys.argv[1]), sys.argv[2].encode(), os.getpid()


def stat(p):
    try:
        with open(f"/proc/{p}/stat") as f:
            rest = f.read().rsplit(")", 1)[1].split()
        return int(rest[1]), rest[19]  # parent pid, start time (ticks since boot)
    except (OSError, IndexError, ValueError):
        return None


def carries_marker(p):
    try:
        with open(f"/proc/{p}/environ", "rb") as f:
            return marker in f.read().split(b"\0")
    except OSError:
        return False


# While the driver lives, remember its descendants (GCS, raylet, Ray's agents, workers) by
# pid and start time: Ray's agents rename themselves (setproctitle), which can overwrite
# the environment that carries the marker, so the marker alone misses them.
known = {}
while os.getppid() == driver:  # re-parented once the driver is gone (even by SIGKILL)
    procs = {int(p): stat(p) for p in os.listdir("/proc") if p.isdigit()}
    tree = {driver}
    grew = True
    while grew:
        grew = False
        for p, st in procs.items():
            if st and st[0] in tree and p not in tree and p != me:
                tree.add(p)
                known[p] = st[1]
                grew = True
    time.sleep(0.5)
for _ in range(3):
    for p in os.listdir("/proc"):
        if not p.isdigit() or int(p) == me:
            continue
        st = stat(p)
        ours = (st is not None and known.get(int(p)) == st[1]) or carries_marker(p)
        if ours:
            try:
                os.kill(int(p), signal.SIGKILL)
            except OSError:
                pass
    time.sleep(0.5)
