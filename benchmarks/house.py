"""The state of the house: README length, docs, module sizes, repeated blocks, layering.

    python benchmarks/house.py [--json]

Prints: README.md lines; the files in docs/ (top level); the largest Python
module outside tests/ and its lines; the modules over MODULE_LIMIT lines
(tests/ excluded; those in device/ named apart); the pairs of repeated
blocks whose two sides are both outside tests/, counted by the `duplicates`
clone detector on PATH (`duplicates --most 200 --seconds 60`, identical or
same-shape runs of 6+ lines; null when it is absent, and a count that
`--most` cut is a lower bound, said so); whether the layering tests pass
(every test whose name contains `layer`, and
tests/test_convert.py::test_packages_import_one_way, run with pytest).
With --json the last line is
{"readme_lines", "largest_module_lines", "modules_over_300", "duplicate_pairs", "layering_ok"}.
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from host.checks import EXIT_USAGE, Parser, UsageError  # noqa: E402

MODULE_LIMIT = 300                      # lines: a module longer than this has more than one job
DUPLICATES_ARGS = ["--most", "200", "--seconds", "60"]
LAYER_TESTS = ["-k", "layer or test_packages_import_one_way", "tests/"]
#: one row of `duplicates`: "D12 a.py:10-24 ~ b.py:40-54 ..."
ROW = re.compile(r"^D\d+\s+(\S+?):\d+-\d+\s+~\s+(\S+?):\d+-\d+")
MORE = re.compile(r"^\(\+(\d+) more pairs\)")


def python_modules(root=ROOT):
    """Tracked (and untracked, not ignored) .py files relative to root, tests/ excluded."""
    p = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.py"],
                       cwd=root, capture_output=True, text=True)
    return sorted(f for f in p.stdout.split() if not in_tests(f) and os.path.isfile(os.path.join(root, f)))


def in_tests(path):
    return path == "tests" or path.startswith("tests/")


def line_count(path):
    with open(path, "rb") as f:
        return sum(1 for _ in f)


def module_sizes(files, root=ROOT):
    """{path: lines}."""
    return {f: line_count(os.path.join(root, f)) for f in files}


def over(sizes, limit=MODULE_LIMIT):
    """Paths with more than `limit` lines, longest first."""
    return sorted((f for f, n in sizes.items() if n > limit), key=lambda f: (-sizes[f], f))


def outside_test_pairs(text):
    """(pairs with both sides outside tests/, rows read, pairs `--most` left unlisted) of `duplicates` output."""
    both, rows, more = 0, 0, 0
    for ln in text.splitlines():
        m = ROW.match(ln.strip())
        if m:
            rows += 1
            both += not (in_tests(m.group(1)) or in_tests(m.group(2)))
        m = MORE.match(ln.strip())
        if m:
            more = int(m.group(1))
    return both, rows, more


def duplicates(root=ROOT):
    """(pairs outside tests, note) or (None, why)."""
    exe = shutil.which("duplicates")
    if exe is None:
        return None, "the `duplicates` clone detector is not on PATH"
    p = subprocess.run([exe] + DUPLICATES_ARGS, cwd=root, capture_output=True, text=True)
    both, rows, more = outside_test_pairs(p.stdout)
    note = "`duplicates %s` (%s): %d rows, %d with both sides outside tests/" % (
        " ".join(DUPLICATES_ARGS), exe, rows, both)
    if more:
        note += "; %d more pairs not listed, so a lower bound" % more
    incomplete = [ln for ln in p.stdout.splitlines() if ln.startswith("incomplete:")]
    return both, note + ("; " + incomplete[0] if incomplete else "")


def layering(root=ROOT):
    """(ok, the pytest summary line)."""
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"] + LAYER_TESTS,
                       cwd=root, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", "")))
    lines = [ln for ln in p.stdout.splitlines() if ln.strip()]
    return p.returncode == 0, (lines[-1] if lines else p.stderr.strip()[-200:])


def summary(readme_lines, sizes, dup_pairs, layering_ok):
    """The last --json line."""
    return {"readme_lines": readme_lines, "largest_module_lines": max(sizes.values()) if sizes else 0,
            "modules_over_300": len(over(sizes)), "duplicate_pairs": dup_pairs, "layering_ok": layering_ok}


def main(argv=None):
    ap = Parser(prog="benchmarks/house.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    try:
        a = ap.parse_args(argv)
    except UsageError as e:
        print("benchmarks/house.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    readme = line_count(os.path.join(ROOT, "README.md"))
    docs = sorted(f for f in os.listdir(os.path.join(ROOT, "docs")) if os.path.isfile(os.path.join(ROOT, "docs", f)))
    sizes = module_sizes(python_modules())
    big = over(sizes)
    largest = big[0] if big else max(sizes, key=sizes.get)
    dup, dup_note = duplicates()
    ok, layer_note = layering()
    print("README.md: %d lines" % readme)
    print("docs/: %d files: %s" % (len(docs), ", ".join(docs)))
    print("largest module: %s, %d lines" % (largest, sizes[largest]))
    print("modules over %d lines (tests/ excluded): %d, of them in device/: %d" % (
        MODULE_LIMIT, len(big), sum(f.startswith("device/") for f in big)))
    for f in big:
        print("  %5d  %s" % (sizes[f], f))
    print("repeated-block pairs outside tests/: %s (%s)" % ("null" if dup is None else dup, dup_note))
    print("layering tests: %s (%s)" % ("pass" if ok else "FAIL", layer_note))
    if a.json:
        print(json.dumps(summary(readme, sizes, dup, ok)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
