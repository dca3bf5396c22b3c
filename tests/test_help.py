"""The command line's help against the README: every flag the README names exists, every
command it lists is there, and every option's help says what it does and its default."""
import argparse
import os
import re

from catadioptric.cli import build_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _commands():
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return p, dict(sub.choices)


def test_every_flag_in_the_readme_exists():
    p, cmds = _commands()
    opts = {o for parser in [p, *cmds.values()] for a in parser._actions
            for o in a.option_strings}
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    # other programs' flags in the README (`ray start --head …`) are not ours
    others = {f for span in re.findall(r"`(ray [^`]*)`", text)
              for f in re.findall(r"--[a-z][a-z0-9-]+", span)}
    flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]+", text)) - others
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
