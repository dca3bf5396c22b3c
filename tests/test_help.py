"""The command line's help against the documentation: every flag that README.md and
docs/*.md name exists, every command is named there, and every option's help says what it
does and its default."""
import argparse
import glob
import os
import re

from catadioptric.cli import build_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _commands():
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return p, dict(sub.choices)


def _documentation() -> str:
    """README.md and every page of docs/ but docs/benchmarks.md (written from the benchmark
    JSON by ``python -m benchmarks.docs``: the commands it quotes are the benchmarks')."""
    paths = [os.path.join(ROOT, "README.md")] + sorted(
        f for f in glob.glob(os.path.join(ROOT, "docs", "*.md"))
        if os.path.basename(f) != "benchmarks.md")
    assert len(paths) > 1, paths
    return "\n".join(open(f, encoding="utf-8").read() for f in paths)


def test_every_flag_in_the_readme_exists():
    p, cmds = _commands()
    opts = {o for parser in [p, *cmds.values()] for a in parser._actions
            for o in a.option_strings}
    text = _documentation()
    # other programs' command lines in the docs (`ray start --head …`, `python -m
    # benchmarks.run --out …`, pytest's): their flags are not ours
    ours = re.sub(r"`(?:ray|python -m benchmarks\.)[^`]*`|python -m pytest[^`\n]*", "", text)
    flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]+", ours))
    assert flags and not flags - opts, sorted(flags - opts)
    for name in cmds:
        assert f"`{name}`" in text or f"catadioptric {name}" in text, name
    assert "make install" in text


def test_every_option_is_described_with_its_default():
    _, cmds = _commands()
    for name, parser in cmds.items():
        helptext = parser.format_help()
        for a in parser._actions:
            if not a.option_strings or a.help == argparse.SUPPRESS or "-h" in a.option_strings:
                continue
            assert a.help, (name, a.option_strings)
            d = a.default
            if d is not None and d is not False and not a.required:
                assert "default" in parser._get_formatter()._get_help_string(a), (
                    name, a.option_strings)
        assert "``" not in helptext, name
    p, _ = _commands()
    assert "``" not in p.format_help()
