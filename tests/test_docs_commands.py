"""Every `trainer ...` and `python -m hal_sim ...` command that README.md and
docs/*.md name parses: its subcommand exists and every flag it names is an
option of that command; a concrete command (in an indented block, no `[`,
`|` or `...`) parses as a whole, as the shell would pass it. Commands of
other modules (`python -m hal_sim.fitting`, `python -m trainer.defaults`,
`python -m boards.build`, `python benchmarks/X.py`) name only flags their
`--help` lists. (The quickstart runs end to end in tests/test_quickstart.py.)"""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from host.checks import UsageError

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
INLINE = re.compile(r"`([^`]+)`")
FLAG = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
SYNOPSIS = re.compile(r"[\[|]|\.\.\.")


def _commands(path):
    """[(line number, command text, concrete)] of one markdown file."""
    out, block = [], []
    lines = path.read_text().splitlines()
    for i, ln in enumerate(lines, 1):
        if ln.startswith("    ") and ln.strip():
            s = ln.strip()
            if s.startswith("[") and block:              # a synopsis continued on the next line
                n, prev, _ = block[-1]
                block[-1] = (n, prev + " " + s, False)
                continue
            block.append((i, s, True))
            continue
        out += block
        block = []
        out += [(i, m, False) for m in INLINE.findall(ln)]
    out += block
    found = []
    for i, text, concrete in out:
        text = re.split(r"\s+#\s", text)[0].strip().rstrip("&").strip()
        for part in re.split(r"\s*(?:&&|;)\s*|\s\+\s", text):
            part = part.strip()
            if re.match(r"(trainer(\s|$)|python3? -m (trainer|hal_sim|boards)\b|python3? benchmarks/)", part):
                found.append((i, part, concrete and not SYNOPSIS.search(part)))
    return found


ALL = [(p.relative_to(ROOT).as_posix(), i, c, concrete) for p in DOCS for i, c, concrete in _commands(p)]


def _target(cmd):
    """('trainer', sub, args) | ('hal_sim', None, args) | ('help', module argv, args) | None."""
    words = cmd.split()
    if words[0] == "python3":
        words[0] = "python"
    if words[0] == "trainer" or words[:3] in (["python", "-m", "trainer"], ["python", "-m", "trainer.cli"]):
        rest = words[1:] if words[0] == "trainer" else words[3:]
        return ("trainer", rest[0] if rest else None, rest[1:])
    if words[:3] == ["python", "-m", "hal_sim"]:
        return ("hal_sim", None, words[3:])
    if words[:2] == ["python", "-m"]:
        return ("help", [sys.executable, "-m", words[2]], words[3:])
    if words[0] == "python" and words[1].startswith("benchmarks/"):
        return ("help", [sys.executable, words[1]], words[2:])
    return None


def _trainer_parser(sub):
    from trainer import cli
    p = cli.build_parser(sub)
    return p, p._subparsers._group_actions[0].choices[sub]


_HELP = {}


def _help_text(argv):
    key = tuple(argv)
    if key not in _HELP:
        p = subprocess.run(argv + ["--help"], cwd=ROOT, capture_output=True, text=True, timeout=120)
        _HELP[key] = p.stdout if p.returncode == 0 else None
    return _HELP[key]


def test_the_docs_name_commands():
    subs = {c.split()[1] for _, _, c, _ in ALL if c.startswith("trainer ")}
    assert {"fit", "record", "monitor", "refit", "convert", "eval"} <= subs, sorted(subs)
    assert sum(c.startswith("python -m hal_sim ") for _, _, c, _ in ALL) >= 10
    assert any(concrete for _, _, c, concrete in ALL)


@pytest.mark.parametrize("doc,line,cmd,concrete", ALL, ids=["%s:%d" % (d, n) for d, n, _, _ in ALL])
def test_documented_command_parses(doc, line, cmd, concrete):
    target = _target(cmd)
    assert target is not None, cmd
    kind, sub, args = target
    flags = set(FLAG.findall(" ".join(args)))
    if kind == "trainer":
        from trainer import cli
        if sub is None or sub.startswith("-") or sub.isupper() or sub.endswith(":"):
            return                                   # `trainer --help`, `trainer CMD: error: ...`
        assert sub in cli.COMMANDS, "%s:%d: no trainer subcommand %r" % (doc, line, sub)
        parser, subparser = _trainer_parser(sub)
        unknown = flags - set(subparser._option_string_actions)
        assert not unknown, "%s:%d: trainer %s has no %s" % (doc, line, sub, sorted(unknown))
        if concrete:
            try:
                parser.parse_args(shlex.split(cmd)[1 if cmd.startswith("trainer") else 3:])
            except UsageError as e:
                pytest.fail("%s:%d: %s: %s" % (doc, line, cmd, e))
    elif kind == "hal_sim":
        from hal_sim.__main__ import build_parser
        parser = build_parser()
        unknown = flags - set(parser._option_string_actions)
        assert not unknown, "%s:%d: python -m hal_sim has no %s" % (doc, line, sorted(unknown))
        if concrete:
            try:
                parser.parse_args(shlex.split(cmd)[3:])
            except UsageError as e:
                pytest.fail("%s:%d: %s: %s" % (doc, line, cmd, e))
    else:
        text = _help_text(sub)
        assert text is not None, "%s:%d: `%s --help` fails" % (doc, line, " ".join(sub[1:]))
        unknown = {f for f in flags if not re.search(r"(?<![\w-])%s(?![\w-])" % re.escape(f), text)}
        assert not unknown, "%s:%d: `%s --help` lists no %s" % (doc, line, " ".join(sub[1:]), sorted(unknown))


def test_a_wrong_subcommand_flag_or_value_fails():
    for cmd in ("trainer fit a.npz --out w.py --bogus", "trainer fitt a.npz", "python -m hal_sim --fastest",
                "python -m hal_sim --fast --seed x", "trainer record --out r.npz"):      # (--port is required)
        with pytest.raises((AssertionError, pytest.fail.Exception)):
            test_documented_command_parses("x.md", 1, cmd, True)


def test_commands_are_found_in_blocks_inline_and_continued_synopses(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("Run `trainer monitor --port P --mode run` or\n\n"
                  "    trainer fit A.npz --out w.py   # a comment\n"
                  "    trainer eval W DATA... [--json]\n"
                  "                [--plot cm.png]\n"
                  "    cd build && python -m hal_sim --fast &\n")
    assert _commands(md) == [(1, "trainer monitor --port P --mode run", False),
                             (3, "trainer fit A.npz --out w.py", True),
                             (4, "trainer eval W DATA... [--json] [--plot cm.png]", False),
                             (6, "python -m hal_sim --fast", True)]
