"""Docstrings and comments say what and why; measurements live in the benchmark JSON
(``benchmarks/results/``, rendered into ``docs/benchmarks.md``). So no source file of the
four packages names a CPU model, an instruction set or a commit hash — the marks a timing
log leaves — in its text (a line that formats a machine record says so: "machine record")."""
import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = ("catadioptric", "simulator", "features", "scenes")
#: a timing log's marks: CPU models and instruction sets, and a 7–40 digit hex word that has
#: a letter and a digit (a commit hash; colours and constants like 0xD351 are written
#: differently)
LOG = re.compile(r"\b(EPYC|Xeon|Ryzen|Core i[3579]|AVX)|(?<![#x\w])(?=[0-9a-f]*[a-f])"
                 r"(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")


def test_the_pattern_finds_what_it_looks_for():
    assert LOG.search("measured on an AMD EPYC at 543463f")
    assert LOG.search("(bb0b344)") and not LOG.search("#c0c0c0 0xD351 1234567 deadbeef")


def test_no_measurement_log_in_the_source():
    hits = []
    for folder in FOLDERS:
        for d, dirs, files in os.walk(os.path.join(ROOT, folder)):
            dirs[:] = [x for x in dirs if x != "__pycache__"]
            for f in files:
                if f.endswith(".py"):
                    path = os.path.join(d, f)
                    with open(path, encoding="utf-8") as fh:
                        for n, line in enumerate(fh, 1):
                            if LOG.search(line) and "machine record" not in line:
                                hits.append(f"{os.path.relpath(path, ROOT)}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)
