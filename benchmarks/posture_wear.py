"""Flash wear of the posture record (`device.safety.posture`): writes per minute of
use, old rule against new, and what that means for a Pico's flash.

    python benchmarks/posture_wear.py [--subjects 1-5] [--seeds 1-5] [--lfs-saves N]
                                      [--hours-per-day H] [--json]

1. Sessions: the default `python -m hal_sim` session (`hal_sim.scenario.
   DEFAULT_STEPS`, prompted, 25.5 s, a gesture about every 1.6 s: dense,
   continuous use) per calibrated subject and session seed, the device App
   in-process on the shipped weights (a subject other than theirs, DEFAULT_SUBJECT, makes more false
   movements with them: more settle events, so more writes). Each session
   feeds the commanded posture to three keepers at once, so every rule sees
   the same movements: the App's own (`new`, hand_config defaults), one with
   POSTURE_MOVING_SAVE_DD = 0 (`settled`: the slew-step rule only) and one
   with the rule before both (`old`, `old_rule`: only the 2 s rate limit).
   Per rule: flash writes per minute (the first-boot record not counted),
   writes per settle event, and the largest distance (degrees, per servo)
   between the commanded posture and the record, in settled windows and in
   any window: what a power cut there makes the power-up command.
2. LittleFS: `--lfs-saves` records written by `device.safety.posture.FileStore` (two
   slot files rewritten in place, alternately) and, for reference, by one file
   written to a temporary name and renamed over the record, under
   the real `micropython` (its `vfs.VfsLfs2`, the rp2 port's file system, with
   the rp2 port's progsize=256) on a RAM block device of a Pico's geometry (LFS_BLOCKS blocks of
   4096 bytes, the 1.4 MB file system of a 2 MB Pico) counting the erases of
   every block: erases per record and on the most-erased block.
3. Lifetime at `--hours-per-day` of use as dense as the sessions (default
   16 h: awake all day, a pessimistic duty), ERASE_CYCLES (100,000) erases
   per block: LittleFS spreads its erases over the free blocks (it moves a
   metadata pair on after 100 erases; the most-erased block's count above
   shows it), so years = ERASE_CYCLES x free blocks / (erases per record x
   records per day); a store that erases one fixed sector per record
   (CircuitPython's `microcontroller.nvm`) lasts ERASE_CYCLES records.
With --json the last stdout line is one JSON object.
"""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

LFS_BLOCKS = 352                # 1408 KB / 4 KB: the rp2 port's file system on a 2 MB Pico
LFS_BLOCK_BYTES = 4096
ERASE_CYCLES = 100000           # per block, flash datasheet endurance (W25Q16JV: 100k)
OLD_LAG_DD = 1 << 20            # a lag no servo travel reaches: never "write now"


RULES = ("old", "settled", "new")
RULE_TEXT = {
    "old": "old: settled, >= 1 deg, at most once per 2 s",
    "settled": "new without mid-movement records (POSTURE_MOVING_SAVE_DD = 0)",
    "new": "new (default): + a mark before a movement, settled beyond one slew step at once, + every 30 deg",
}


def old_rule(keeper):
    """Turn a PostureKeeper into the rule before the slew-step write: a
    settled posture is written only if a servo moved >= POSTURE_SAVE_MIN_DD,
    at most once per POSTURE_SAVE_MIN_S; nothing during a movement."""
    for i in range(keeper.n):
        keeper.lag_dd[i] = OLD_LAG_DD
    keeper.moving_dd = 0
    return keeper


def use_old_rule():
    """Every PostureKeeper made from now on in this process has the old rule
    (benchmarks/faults.py --rule old)."""
    from device.safety import posture
    init = posture.PostureKeeper.__init__
    if getattr(init, "old_rule", False):
        return

    def __init__(self, *a, **k):
        init(self, *a, **k)
        old_rule(self)
    __init__.old_rule = True
    posture.PostureKeeper.__init__ = __init__


class Lag:
    """Largest |commanded posture - record| per servo (deci-degrees): in
    settled windows, and in any window (a power cut there steps this far)."""

    def __init__(self, n):
        self.settled_dd = [0] * n
        self.any_dd = [0] * n

    def see(self, keeper, pos):
        if not keeper.has_saved:
            return
        settled = keeper.still >= keeper.settle
        for i in range(keeper.n):
            d = abs(pos[i] - keeper.saved[i])
            if d > self.any_dd[i]:
                self.any_dd[i] = d
            if settled and d > self.settled_dd[i]:
                self.settled_dd[i] = d


def session(model, subject, seed):
    """One default session; per rule: writes after boot, settle events, lags."""
    from device import hand_config
    from device.app import App
    from device.safety.posture import PostureKeeper
    from hal_sim.flash import MemStore
    from hal_sim.hal import SimHAL
    from hal_sim.scenario import Scenario
    from hal_sim.subjects import named
    from hal_sim.world import World
    world = World(seed=seed, scenario=Scenario(fs=model.fs), fs=model.fs, subject=named(subject), prompted=True)
    hal = SimHAL(world, block=model.hop)
    app = App(hal, model=model)
    n, hop_us = app.servos.n, app.hop_us
    keepers = {"old": old_rule(PostureKeeper(n, app.cfg, hop_us, MemStore(), None)),
               "settled": PostureKeeper(n, hand_config.Config(app.cfg, POSTURE_MOVING_SAVE_DD=0), hop_us,
                                        MemStore(), None),
               "new": app.posture}
    app.start()
    for k in ("old", "settled"):
        keepers[k].begin(app.angles)
    boot = {k: kp.writes for k, kp in keepers.items()}
    lag = {k: Lag(n) for k in keepers}
    settles = 0
    still = 0
    last = list(app.angles)
    settle = app.cfg.POSTURE_SETTLE_WINDOWS
    end = int(round(world.scenario.seconds * world.fs))
    while world.t < end:
        if app.step():
            for k in ("old", "settled"):
                keepers[k].update(app.angles)
            for k, kp in keepers.items():
                lag[k].see(kp, app.angles)
            now = list(app.angles)
            if now != last:
                still = 0
                last = now
            else:
                still += 1
                settles += still == settle          # a settle event: still for POSTURE_SETTLE_WINDOWS
    if world.slew.violations:
        raise RuntimeError("slew violations in the session: %r" % world.slew.violations[:3])
    minutes = world.t / world.fs / 60.0
    out = {"subject": str(subject), "seed": seed, "minutes": round(minutes, 3), "settle_events": settles}
    for k, kp in keepers.items():
        w = kp.writes - boot[k]
        out[k] = {"writes": w, "writes_per_min": round(w / minutes, 2), "errors": kp.errors,
                  "max_settled_lag_deg": [round(d / 10.0, 1) for d in lag[k].settled_dd],
                  "max_lag_deg": [round(d / 10.0, 1) for d in lag[k].any_dd]}
    return out


LFS_SCRIPT = r"""
import os, vfs
from array import array
from device.safety.posture import FileStore, encode, record_len


class RamFlash:
    # rp2.Flash's block protocol on RAM, counting erases per block
    def __init__(self, bs, n):
        self.bs = bs
        self.n = n
        self.mv = memoryview(bytearray(b"\xff" * (bs * n)))
        self.erases = array("i", [0] * n)
        self.ff = b"\xff" * bs

    def readblocks(self, b, buf, off=0):
        a = b * self.bs + off
        buf[:] = self.mv[a:a + len(buf)]

    def writeblocks(self, b, buf, off=None):
        if off is None:
            for i in range(len(buf) // self.bs):
                self.ioctl(6, b + i)
            off = 0
        a = b * self.bs + off
        self.mv[a:a + len(buf)] = buf

    def ioctl(self, op, arg):
        if op == 4:
            return self.n
        if op == 5:
            return self.bs
        if op == 6:
            self.erases[arg] += 1
            a = arg * self.bs
            self.mv[a:a + self.bs] = self.ff
        return 0


dev = RamFlash(BLOCK_BYTES, BLOCKS)
vfs.VfsLfs2.mkfs(dev, progsize=256)            # as the rp2 port formats and mounts it (_boot.py)
vfs.mount(vfs.VfsLfs2(dev, progsize=256), "/flash")
def _copy_tree(d):                             # the firmware's files, as on a board
    os.mkdir("/flash/" + d)
    for name in os.listdir(d):
        if name.endswith(".py"):
            with open(d + "/" + name) as f:
                src = f.read()
            with open("/flash/" + d + "/" + name, "w") as f:
                f.write(src)
        elif os.stat(d + "/" + name)[0] & 0x4000 and name != "__pycache__":
            _copy_tree(d + "/" + name)


_copy_tree("device")
s = os.statvfs("/flash")
free = s[3]


class RenameStore:
    # the reference: one record in one file, written to a temporary file renamed over it
    slots = 1
    def save(self, i, buf):
        with open("/flash/posture.tmp", "wb") as f:
            f.write(buf)
        try:
            os.rename("/flash/posture.tmp", "/flash/posture.bin")
        except OSError:
            os.remove("/flash/posture.bin")
            os.rename("/flash/posture.tmp", "/flash/posture.bin")


st = FileStore("/flash/posture") if IN_PLACE else RenameStore()
buf = bytearray(record_len(3))
e0 = array("i", dev.erases)
for k in range(SAVES):
    encode(buf, [600 + k % 700, 600, 900], 3, k)
    st.save(k % st.slots, buf)
e = [dev.erases[i] - e0[i] for i in range(BLOCKS)]
print("LFS", SAVES, sum(e), max(e), sum(1 for x in e if x), free, int(IN_PLACE))
"""


def lfs_wear(saves, in_place=True):
    """(records, erases, erases of the most-erased block, blocks erased at
    least once, free blocks with the firmware's device/ files on the file
    system, 1 if in place). `in_place`: the shipped FileStore (two slot
    files rewritten in place); False: the reference, one file by temp + rename."""
    code = LFS_SCRIPT.replace("BLOCK_BYTES", str(LFS_BLOCK_BYTES)).replace("BLOCKS", str(LFS_BLOCKS)) \
        .replace("SAVES", str(saves)).replace("IN_PLACE", repr(in_place))
    env = dict(os.environ, MICROPYPATH=ROOT + os.pathsep + ".frozen")
    p = subprocess.run(["micropython", "-X", "heapsize=16M", "-c", code], capture_output=True, text=True,
                       env=env, cwd=ROOT, timeout=3600)
    if p.returncode != 0:
        raise RuntimeError("micropython: %s" % p.stderr.strip()[-300:])
    line = [x for x in p.stdout.splitlines() if x.startswith("LFS ")][-1].split()
    return tuple(int(x) for x in line[1:])


def main(argv=None):
    from host.checks import Parser, UsageError, int_span
    ap = Parser(prog="python benchmarks/posture_wear.py", description=__doc__.split("\n")[0])
    ap.add_argument("--subjects", default="1-5", help="calibrated subjects, e.g. 1-5 (default %(default)s)")
    ap.add_argument("--seeds", default="1-5", help="session seeds per subject (default %(default)s)")
    ap.add_argument("--lfs-saves", type=int, default=20000, metavar="N",
                    help="records written on the simulated LittleFS (default %(default)s; 0: skip)")
    ap.add_argument("--hours-per-day", type=float, default=16.0, metavar="H",
                    help="hours of use per day at the sessions' density (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    try:
        a = ap.parse_args(argv)
        subjects = int_span(a.subjects, 0, 2 ** 31 - 1, "--subjects")
        seeds = int_span(a.seeds, 0, 2 ** 31 - 1, "--seeds")
        if a.lfs_saves < 0 or a.lfs_saves > 10 ** 7:
            raise UsageError("--lfs-saves: must be 0..10000000, got %d" % a.lfs_saves)
        if not 0 < a.hours_per_day <= 24:
            raise UsageError("--hours-per-day: must be in (0, 24], got %g" % a.hours_per_day)
    except UsageError as e:             # a command-line mistake: one line, exit 2
        ap.exit(2, "%s: %s\n" % (ap.prog, e))
    from hal_sim.session import load_weights
    model = load_weights()
    rows = []
    print("writes per minute per rule (first-boot record not counted)")
    print("%-7s %4s %8s %6s %9s %9s %9s" % ("subject", "seed", "minutes", "settle", *RULES))
    for subj in subjects:
        for seed in seeds:
            r = session(model, subj, seed)
            rows.append(r)
            print("%-7s %4d %8.3f %6d %9.2f %9.2f %9.2f" % (
                r["subject"], seed, r["minutes"], r["settle_events"], *(r[k]["writes_per_min"] for k in RULES)))
    minutes = sum(r["minutes"] for r in rows)
    settles = sum(r["settle_events"] for r in rows)
    from device import hand_config as HC
    from device.hand.servo import slew_step_dd
    steps = [slew_step_dd(s, 32000) / 10.0 for s in HC.SERVO_SLEW_DDPS]
    tot = {}
    deg = lambda v: "/".join("%.1f" % x for x in v)  # noqa: E731
    print("all %d sessions: %.2f min, %d settle events; one window's slew step %s deg (thumb/fingers/wrist)"
          % (len(rows), minutes, settles, deg(steps)))
    print("%-8s %9s %9s %9s  %-20s %-20s  %s" % ("rule", "writes", "w/min", "w/settle", "settled lag max deg",
                                                   "any-window lag deg", "rule"))
    for k in RULES:
        w = sum(r[k]["writes"] for r in rows)
        tot[k] = {"writes": w, "writes_per_min": round(w / minutes, 2),
                  "max_writes_per_min": max(r[k]["writes_per_min"] for r in rows),
                  "writes_per_settle_event": round(w / max(1, settles), 3),
                  "max_settled_lag_deg": [max(r[k]["max_settled_lag_deg"][i] for r in rows) for i in range(3)],
                  "max_lag_deg": [max(r[k]["max_lag_deg"][i] for r in rows) for i in range(3)]}
        t = tot[k]
        print("%-8s %9d %9.2f %9.2f  %-20s %-20s  %s" % (k, w, t["writes_per_min"], t["writes_per_settle_event"],
                                                     deg(t["max_settled_lag_deg"]), deg(t["max_lag_deg"]),
                                                     RULE_TEXT[k]))
    res = {"sessions": rows, "total": tot, "settle_events": settles, "minutes": round(minutes, 3),
           "slew_step_deg": steps, "hours_per_day": a.hours_per_day}
    if a.lfs_saves:
        saves, erases, worst, touched, free, in_place = lfs_wear(a.lfs_saves)
        r_saves, r_erases, r_worst, r_touched, _, _ = lfs_wear(a.lfs_saves, in_place=False)
        per_rec = erases / saves
        res["lfs"] = {"saves": saves, "erases": erases, "worst_block_erases": worst, "blocks_erased": touched,
                      "blocks": LFS_BLOCKS, "free_blocks": free,
                      "rename": {"erases": r_erases, "worst_block_erases": r_worst, "blocks_erased": r_touched}}
        print("LittleFS (micropython vfs.VfsLfs2, progsize 256, %d x %d-byte blocks, device/ on it: %d free), "
              "%d records each:" % (LFS_BLOCKS, LFS_BLOCK_BYTES, free, saves))
        print("  FileStore on LittleFS (two slot files, in place): %d block erases (%.4f per record); most-erased block %d, "
              "%d blocks erased" % (erases, per_rec, worst, touched))
        print("  reference: one file, temp file + rename: %d block erases (%.4f per record); most-erased "
              "block %d, %d blocks erased" % (r_erases, r_erases / r_saves, r_worst, r_touched))
        r_per_rec = r_erases / r_saves
        # how uneven the spread is once the allocator has been round the free blocks: the
        # most-erased block against the mean of the blocks erased (the longer rename run)
        spread = max(1.0, r_worst / (r_erases / r_touched)) if r_touched >= free else None
        if spread is not None:
            print("  most-erased block / mean of the erased blocks after a round of all free blocks (rename "
                  "run): %.2f; the years below divided by it in brackets" % spread)
        res["lfs"]["spread"] = spread
        for k in RULES:
            per_day = tot[k]["writes_per_min"] * 60 * a.hours_per_day
            busiest = tot[k]["max_writes_per_min"] * 60 * a.hours_per_day

            def years(rate, per):
                # LittleFS moves a metadata pair on after block_cycles (100) erases: the erases
                # spread over the free blocks (the most-erased block above stays near 100)
                return ERASE_CYCLES * free / (per * rate) / 365.0 if rate else float("inf")
            # a store without wear levelling (CircuitPython's microcontroller.nvm: one sector
            # erased per record)
            nvm_days = ERASE_CYCLES / per_day if per_day else float("inf")
            res["lfs"][k] = {"records_per_day": round(per_day), "years": round(years(per_day, per_rec), 1),
                             "years_at_busiest_session": round(years(busiest, per_rec), 1),
                             "years_rename": round(years(per_day, r_per_rec), 1), "nvm_days": round(nvm_days, 2)}
            sp = spread or 1.0
            print("%-8s %.0f records/day at %g h/day -> LittleFS in place %.0f years [%.0f] (%.0f [%.0f] at the "
                  "busiest session's rate), with temp + rename %.0f [%.0f] years; one sector erased per record "
                  "(CircuitPython nvm): %.1f days"
                  % (k, per_day, a.hours_per_day, years(per_day, per_rec), years(per_day, per_rec) / sp,
                     years(busiest, per_rec), years(busiest, per_rec) / sp, years(per_day, r_per_rec),
                     years(per_day, r_per_rec) / sp, nvm_days))
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
