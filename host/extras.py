"""Which `pip install` extra brings a missing third-party module, and the one
line that says so (`install myohand[train] for trainer fit ...`).

The extras (pyproject.toml): sim (matplotlib: plots, live view), train
(torch, tqdm, matplotlib, pyserial: trainer fit / compare and everything
else), link (pyserial: trainer record / monitor on a board), board
(mpy-cross, mpremote: python -m boards.build and the copy to a board),
micropython (board + the unix micropython the tests run), test (all of them
+ pytest, hypothesis).
"""

# top-level module name -> (extra, what it is)
EXTRA_OF = {
    "torch": ("train", "torch"),
    "tqdm": ("train", "tqdm"),
    "serial": ("link", "pyserial"),
    "matplotlib": ("sim", "matplotlib"),
    "mpy_cross": ("board", "mpy-cross"),
    "mpremote": ("board", "mpremote"),
    "pytest": ("test", "pytest"),
    "hypothesis": ("test", "hypothesis"),
}
# what a command needs beyond numpy: the extra named first for it
COMMAND_EXTRA = {"trainer fit": "train", "trainer compare": "train", "trainer record": "link",
                 "trainer monitor": "link"}


def missing(err):
    """The top-level module a ModuleNotFoundError is about, if an extra brings it; else None."""
    name = (getattr(err, "name", None) or "").split(".")[0]
    return name if name in EXTRA_OF else None


def message(module, what):
    """One line: which extra to install for `what` (e.g. "trainer fit") when `module` is missing."""
    extra, package = EXTRA_OF[module]
    extra = COMMAND_EXTRA.get(what, extra) if extra != "sim" else extra
    return ("install myohand[%s] for %s (%s is missing): pip install -e '.[%s]'"
            % (extra, what, package, extra))
