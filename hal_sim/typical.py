"""What a session's figures usually are, so one run's summary can be judged.

SHIPPED: the shipped default weights (device/trained/weights.py) on the default
subject (hal_sim.subjects.DEFAULT_SUBJECT) and the built-in script, seeds
1-5, measured with `for s in 1 2 3 4 5; do python -m hal_sim --fast --seed $s
--json; done` (this tree, the weights of session 6). `lines(res)` says who ran
(weights, subject, seed) and the typical range beside this run's figures.
"""

SHIPPED_WEIGHTS = "device/trained/weights.py"
SHIPPED = {
    "seeds": "1-5",
    "decision_accuracy": (0.768, 0.869),    # min, max over the seeds
    "hold_windows": (0, 0),                 # windows held for a signal fault: none on a clean session
    "false_movements": (0, 3),
    "median_onset_delay_ms": (420, 516),
}


def header(res):
    """One line: which weights, subject and seed this session ran."""
    who = ("replay %s" % res["replay"]) if res.get("replay") else "subject %s, seed %s" % (res.get("subject"),
                                                                                         res.get("seed"))
    w = res.get("weights") or SHIPPED_WEIGHTS
    return "session: weights %s%s, %s, %s" % (w, " (shipped default)" if w == SHIPPED_WEIGHTS else "",
                                              who, res.get("interpreter", "cpython"))


def lines(res, default_subject, default_script=True):
    """Lines after the summary: the typical range it can be judged against."""
    s = SHIPPED
    rng = ("typical for the shipped weights on subject %s, built-in script, seeds %s: decision accuracy "
           "%.0f-%.0f %%, hold windows %d-%d (windows held for a signal fault), false movements %d-%d, "
           "median onset %d-%d ms"
           % (default_subject, s["seeds"], 100 * s["decision_accuracy"][0], 100 * s["decision_accuracy"][1],
              s["hold_windows"][0], s["hold_windows"][1], s["false_movements"][0], s["false_movements"][1],
              s["median_onset_delay_ms"][0], s["median_onset_delay_ms"][1]))
    out = [rng]
    shipped = (res.get("weights") or SHIPPED_WEIGHTS) == SHIPPED_WEIGHTS
    same = (not res.get("replay") and str(res.get("subject")) == str(default_subject) and default_script
            and not res.get("changes") and not res.get("faults"))
    if not (same and shipped):
        out.append("(to compare: the shipped weights on the built-in script, subject %s, this seed: "
                   "python -m hal_sim --fast --seed %s)" % (default_subject, res.get("seed")))
    return out
