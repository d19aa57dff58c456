"""The README's quickstart ("From your recording to your board"), run on the
simulated board from a clean temporary folder, step by step:

    python benchmarks/deploy_journey.py [--json] [--keep DIR]

Steps (each the README's command, as written, in the temporary folder; the
pty the simulated board prints replaces /dev/pts/5):
  board        python -m hal_sim --board-pty --fast &       (a simulated board)
  record       trainer record --port PTY --reps 3 --seconds 3 --out day1.npz
  fit          trainer fit day1.npz --board pico --out my_weights.py
  sim          python -m hal_sim --fast --weights my_weights.py   (+ --json to read its figures)
  build        python -m boards.build pico --weights my_weights.py --out build/pico
  copy         cd build/pico && mpremote cp -r device boards : + cp main.py :main.py + reset
               (mpremote's own command code, its transport a folder standing in for the
               board's filesystem: `FolderBoard`; the folder must then hold the build)
  first-boot   the simulated board with the user's weights (`--board-pty --weights
               my_weights.py`) and `trainer monitor --port PTY --mode run --snapshot m.png
               --seconds 3`: the hand runs (state frames, no boot error)
Then every board's build (`python -m boards.build BOARD`, the shipped default weights of its
rate) and its size against its flash. Prints each step's wall time and outcome; the last line
(with --json) is {"steps": [{"name", "ok", "seconds"}], "boards": {NAME: {"files", "bytes",
"flash_bytes"}}, "sim_accuracy": float}. Exit status 0 when every step passed.
"""

import argparse
import json
import os
import re
import select
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
QUICKSTART_TITLE = "**From your recording to your board**"
README_PTY = "/dev/pts/5"           # the example pty in the README's commands
STEP_TIMEOUT_S = 900


def quickstart_commands(readme=README):
    """The README quickstart's commands (the indented block after its title), in order."""
    text = Path(readme).read_text()
    i = text.index(QUICKSTART_TITLE)
    lines = text[i:].splitlines()
    out, started = [], False
    for ln in lines[1:]:
        if ln.startswith("    ") and ln.strip():
            started = True
            out.append(ln.strip().split("  #")[0].strip())
        elif started:
            break
    return out


def _env():
    env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _argv(cmd):
    """A README command as an argv for this interpreter (`python`, `trainer`)."""
    a = shlex.split(cmd)
    if a[0] == "python":
        return [sys.executable] + a[1:]
    if a[0] == "trainer":
        return [sys.executable, "-m", "trainer.cli"] + a[1:]
    return a


def start_board(argv, cwd):
    """Start a `--board-pty` board; (process, pty path)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                            env=_env())
    r, _, _ = select.select([proc.stdout], [], [], 120)
    if not r:
        proc.kill()
        raise RuntimeError("the simulated board printed no pty within 120 s")
    path = proc.stdout.readline().strip()
    if not path.startswith("/dev/"):
        proc.kill()
        raise RuntimeError("the simulated board printed %r, not a pty: %s" % (path, proc.stderr.read()))
    return proc, path


def stop_board(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run(argv, cwd):
    """(status, stdout, stderr) of a command."""
    r = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, env=_env(), timeout=STEP_TIMEOUT_S)
    return r.returncode, r.stdout, r.stderr


class FolderBoard:
    """What mpremote's file commands need from a board, on a local folder
    (the board's filesystem root); `reset` is recorded."""

    in_raw_repl = False
    mounted = False
    device_name = "folder"

    def __init__(self, root):
        self.root = Path(root)
        self.resets = 0

    def _p(self, path):
        return self.root / path.lstrip("/")

    def enter_raw_repl(self, soft_reset=True, timeout_overall=None):
        self.in_raw_repl = True

    def exit_raw_repl(self):
        self.in_raw_repl = False

    def close(self):
        pass

    def fs_exists(self, path):
        return self._p(path).exists()

    def fs_isdir(self, path):
        return self._p(path).is_dir()

    def fs_mkdir(self, path):
        self._p(path).mkdir()

    def fs_writefile(self, path, data, progress_callback=None):
        self._p(path).write_bytes(data)

    def fs_hashfile(self, path, algo):
        raise OSError(path)

    def exec_raw_no_follow(self, buf):
        if b"machine.reset()" in (buf if isinstance(buf, bytes) else buf.encode()):
            self.resets += 1


def mpremote_copy(cmd, board_root):
    """Run the README's `cd DIR && mpremote ...` with mpremote's own command
    code against `FolderBoard(board_root)`; returns the FolderBoard."""
    from mpremote import main as mpmain
    cd, _, rest = cmd.partition("&&")
    folder = shlex.split(cd)[1]
    args = shlex.split(rest)
    assert args[0] == "mpremote", cmd
    board = FolderBoard(board_root)
    old_init, old_argv, old_cwd = mpmain.State.__init__, sys.argv, os.getcwd()

    def init(self):
        old_init(self)
        self.transport = board

    mpmain.State.__init__ = init
    import contextlib
    import io
    try:
        os.chdir(folder)
        sys.argv = args
        with contextlib.redirect_stdout(io.StringIO()):     # its "cp device :" lines
            status = mpmain.main()
    finally:
        mpmain.State.__init__ = old_init
        sys.argv = old_argv
        os.chdir(old_cwd)
    if status:
        raise RuntimeError("mpremote exited %s" % status)
    return board


def same_tree(a, b):
    """Relative paths under `a` whose bytes differ from (or are missing in) `b`."""
    bad = []
    for p in sorted(Path(a).rglob("*")):
        if p.is_file():
            q = Path(b) / p.relative_to(a)
            if not q.is_file() or q.read_bytes() != p.read_bytes():
                bad.append(str(p.relative_to(a)))
    return bad


def journey(work, log=print, all_boards=True):
    """Run the quickstart in folder `work`; returns the result dict (the
    --json object) with "detail" (per step: its output); `all_boards`: also
    build every board with its default weights (the "boards" figures)."""
    cmds = quickstart_commands()
    by = {}
    for c in cmds:
        key = ("board" if "--board-pty" in c else "record" if " record " in c else
               "fit" if c.startswith("trainer fit") else "sim" if "hal_sim" in c else
               "build" if "boards.build" in c else "copy" if "mpremote" in c else None)
        if key is None or key in by:
            raise RuntimeError("unexpected quickstart command %r" % c)
        by[key] = c
    steps, detail = [], {}
    sim_accuracy = None
    board = None

    def step(name, fn):
        t0 = time.perf_counter()
        try:
            out = fn()
            ok, note = True, out or ""
        except Exception as e:                     # noqa: BLE001 (a step's failure is reported)
            ok, note = False, "%s: %s" % (type(e).__name__, e)
        dt = time.perf_counter() - t0
        steps.append({"name": name, "ok": ok, "seconds": round(dt, 2)})
        detail[name] = note
        log("%-11s %-4s %7.1f s  %s" % (name, "ok" if ok else "FAIL", dt, note.splitlines()[-1][:140]
                                        if note else ""))
        return ok

    def _board():
        nonlocal board
        argv = _argv(by["board"].rstrip("&").strip())
        board = start_board(argv, work)
        return "simulated board on %s" % board[1]

    def _checked(cmd, expect=None):
        st, out, err = run(_argv(cmd), work)
        if st != 0:
            raise RuntimeError("exit %d: %s" % (st, (err.strip().splitlines() or ["?"])[-1]))
        if expect and not re.search(expect, out + err):
            raise RuntimeError("no %r in the output" % expect)
        return out + err

    def _sim():
        nonlocal sim_accuracy
        out = _checked(by["sim"] + " --json")
        res = [ln for ln in out.splitlines() if ln.startswith("{")]
        sim_accuracy = json.loads(res[-1])["decision_accuracy"]
        return "decision accuracy %.1f %%" % (100 * sim_accuracy)

    def _copy():
        root = Path(work) / "board_fs"
        root.mkdir()
        cwd = os.getcwd()
        os.chdir(work)
        try:
            fb = mpremote_copy(by["copy"], root)
        finally:
            os.chdir(cwd)
        built = Path(work) / shlex.split(by["copy"].split("&&")[0])[1]
        bad = same_tree(built, root)
        if bad or fb.resets != 1:
            raise RuntimeError("the board's folder differs from the build in %s; resets %d" % (bad[:3], fb.resets))
        return "%d files on the board, reset sent" % sum(1 for p in root.rglob("*") if p.is_file())

    def _first_boot():
        w = shlex.split(by["sim"])[shlex.split(by["sim"]).index("--weights") + 1]
        proc, pty = start_board([sys.executable, "-m", "hal_sim", "--board-pty", "--weights", w], work)
        try:
            out = _checked("trainer monitor --port %s --mode run --snapshot first_boot.png --seconds 3" % pty,
                           r"monitor:")
        finally:
            stop_board(proc)
        line = [ln for ln in out.splitlines() if ln.startswith("monitor:")][-1]
        nums = [float(x) for x in re.findall(r"[0-9.]+", line)]
        if len(nums) < 3 or nums[2] <= 0:
            raise RuntimeError("no state frames: %s" % line)
        return line

    try:
        if step("board", _board):
            pty = board[1]
            step("record", lambda: _checked(by["record"].replace(README_PTY, pty), r"saved "))
        stop_board(board[0]) if board else None
        step("fit", lambda: _checked(by["fit"], r"runs on: "))
        step("sim", _sim)
        step("build", lambda: _checked(by["build"], r"total \d+ bytes"))
        step("copy", _copy)
        step("first-boot", _first_boot)
    finally:
        if board:
            stop_board(board[0])
    boards = {}
    from boards import build as bbuild
    from boards import profiles
    for name in profiles.HARDWARE if all_boards else ():
        out, placed, p = bbuild.build(name, out=Path(work) / "all" / name)
        boards[name] = {"files": len(placed), "bytes": sum(n for _, n in placed), "flash_bytes": p["flash_bytes"]}
        log("board %-12s %3d files %8d bytes of %8d (%.1f %%)" % (name, len(placed), boards[name]["bytes"],
                                                                  p["flash_bytes"],
                                                                  100.0 * boards[name]["bytes"] / p["flash_bytes"]))
    return {"steps": steps, "boards": boards, "sim_accuracy": sim_accuracy, "detail": detail}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python benchmarks/deploy_journey.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--keep", metavar="DIR", help="run in DIR (must not exist) and keep it")
    a = ap.parse_args(argv)
    if a.keep:
        if os.path.exists(a.keep):
            print("deploy_journey: error: --keep %s exists" % a.keep, file=sys.stderr)
            return 2
        os.makedirs(a.keep)
        res = journey(a.keep)
    else:
        with tempfile.TemporaryDirectory(prefix="myohand_journey_") as tmp:
            res = journey(tmp)
    print("steps: %d of %d ok, %.1f s in all; simulator decision accuracy with the fitted weights: %s"
          % (sum(s["ok"] for s in res["steps"]), len(res["steps"]), sum(s["seconds"] for s in res["steps"]),
             "n/a" if res["sim_accuracy"] is None else "%.1f %%" % (100 * res["sim_accuracy"])))
    if a.json:
        print(json.dumps({k: res[k] for k in ("steps", "boards", "sim_accuracy")}))
    return 0 if all(s["ok"] for s in res["steps"]) else 1


if __name__ == "__main__":
    sys.exit(main())
