#!/usr/bin/env python3
"""Replays between-run estimators on recorded glperf-repro-bench output (standard library only).

    python3 docs/data/replay_between_run.py docs/data/repro-2026-12-24-*.txt

For every (round, size, scene) it reads the learning and held-out run means from the bench's
run lines, then scores, as the bench does, each held-out run against the median of the other
held-out runs with one half-width computed from the learning runs only:

- `conj`: the agent's estimator (agent/src/measure/history.rs): scaled-inverse-chi-square
  prior, 6 % worth 3 runs, 1.96 * sqrt(1 + 1/n) times the posterior's 75 % quantile;
- `logn`: a log-normal prior on the SD (geometric mean 5.4 %, log-SD 0.84: the fit of the
  29 held-out spreads in docs/measurement-method.md), the learning runs' full likelihood, and
  the 95 % posterior-predictive half-width;
- `logn+change`: the same with the measured change of the spread between the learning runs
  and the held-out runs (log-SD 0.43) added to the posterior.

Across rounds it scores every round's held-out runs against the held-out median of another
round of the same size and scene (the same command hours later): with the half-width each run
reported, and with bars that would have met the calibration goal within their own round.

It also prints how well the learning runs' spread predicts the held-out runs' spread (the SD
of log(held-out SD / learning SD)) against what exchangeable runs would give. The reasoning
and the figures are in docs/measurement-method.md ("Calibration on a quiet hour").
"""

import math
import random
import re
import statistics as st
import sys

# chi-square 25 % quantiles (dof 1..30), as in history.rs.
CHI2_25 = [0.1015, 0.5754, 1.2125, 1.9226, 2.6746, 3.4546, 4.2549, 5.0706, 5.8988, 6.7372,
           7.5841, 8.4384, 9.2991, 10.1653, 11.0365, 11.9122, 12.7919, 13.6753, 14.5620,
           15.4518, 16.3444, 17.2396, 18.1373, 19.0373, 19.9393, 20.8434, 21.7494, 22.6572,
           23.5666, 24.4776]
# Cases left out of the summary lines (still printed): what made them no test of the estimator.
EXCLUDE = {
    ("repro-2026-12-24-0247.txt", "128x128", "1"): "two clocks mixed across reruns (fixed in 4fe7523)",
    ("repro-2026-12-24-0317.txt", "700x700", "2"): "one held-out run 2.3x the median",
}
GRID = [math.log(0.001) + i * (math.log(1.0) - math.log(0.001)) / 599 for i in range(600)]


def parse(path):
    cases, size = {}, None
    for line in open(path):
        m = re.match(r"=== (\S+) (\S+) start", line)
        if m:
            size = m.group(1)
            continue
        m = re.match(r"run\s+\d+ (learning|held-out):", line)
        if m and size:
            for scene, ms, half in re.findall(r"s(\d) ([\d.]+) ms ±([\d.]+)%", line):
                key = (path.split("/")[-1], size, scene)
                case = cases.setdefault(key, {"learning": [], "held-out": [], "half": []})
                case[m.group(1)].append(float(ms))
                if m.group(1) == "held-out":
                    case["half"].append(float(half) / 100)
    return cases


def log_sd(xs):
    return st.stdev([math.log(x) for x in xs])


def conj(learning, s0=0.06, nu0=3):
    n = len(learning)
    nu = nu0 + n - 1
    pooled = (nu0 * s0 ** 2 + (n - 1) * log_sd(learning) ** 2) / nu
    return 1.96 * math.sqrt(nu / CHI2_25[nu - 1]) * math.sqrt(1 + 1 / n) * math.sqrt(pooled)


def logn(learning, median=0.054, tau=0.84, change=0.0):
    d = len(learning) - 1
    s2 = log_sd(learning) ** 2
    logp = [-0.5 * ((g - math.log(median)) / tau) ** 2 - d * g - d * s2 / (2 * math.exp(2 * g))
            for g in GRID]
    top = max(logp)
    w = [math.exp(v - top) for v in logp]
    if change > 0:
        step = GRID[1] - GRID[0]
        k = [math.exp(-0.5 * (j * step / change) ** 2) for j in range(-200, 201)]
        w = [sum(w[i - j] * k[j + 200] for j in range(-200, 201) if 0 <= i - j < len(w))
             for i in range(len(w))]
    total = sum(w)
    w = [v / total for v in w]
    scale = math.sqrt(1 + 1 / len(learning))
    lo, hi = 1e-4, 5.0
    for _ in range(50):
        h = (lo + hi) / 2
        cover = sum(wi * math.erf(h / (math.exp(g) * scale) / math.sqrt(2)) for wi, g in zip(w, GRID))
        lo, hi = (h, hi) if cover < 0.95 else (lo, h)
    return h


def score(held_out, half):
    hits = sum(
        abs(x - st.median(held_out[:i] + held_out[i + 1:])) <= half * x
        for i, x in enumerate(held_out)
    )
    return hits / len(held_out), half / (1.96 * st.stdev(held_out) / st.mean(held_out))


def main(paths):
    cases = {}
    for p in paths:
        cases.update(parse(p))
    estimators = [("conj", conj), ("logn", logn), ("logn+change", lambda l: logn(l, change=0.43))]
    met = {name: 0 for name, _ in estimators}
    ratios = []
    for key, c in sorted(cases.items()):
        learning, held = c["learning"], c["held-out"]
        s_l, s_h = log_sd(learning), log_sd(held)
        cells = []
        for name, f in estimators:
            cov, cal = score(held, f(learning))
            good = cov >= 0.85 and 0.7 <= cal <= 2.0
            met[name] += good and key not in EXCLUDE
            cells.append(f"{name} {cov * 100:.0f}%/{cal:.2f}{'' if good else '*'}")
        if key not in EXCLUDE:
            ratios.append(math.log(s_h / s_l))
        note = f" (left out: {EXCLUDE[key]})" if key in EXCLUDE else ""
        print(f"{key[0]} {key[1]} scene {key[2]}: SD of the log means: learning {s_l * 100:.2f}%, held-out "
              f"{s_h * 100:.2f}% | " + " | ".join(cells) + note)
    print(f"of {len(ratios)} cases, meeting coverage >= 85% and calibration 0.7-2.0:", met)
    rng = random.Random(0)
    sim = []
    for _ in range(20000):
        a = [rng.gauss(0, 1) for _ in range(6)]
        b = [rng.gauss(0, 1) for _ in range(22)]
        sim.append(math.log(st.stdev(b) / st.stdev(a)))
    print(f"log(held-out SD / learning SD): SD {st.stdev(ratios):.2f} over {len(ratios)} cases "
          f"(6 learning, 22 held-out runs), exchangeable runs {st.stdev(sim):.2f}")
    across_rounds(cases)



def across_rounds(cases):
    """Scores every round's held-out runs against the held-out median of *another* round of the
    same size and scene (the same command hours later), with the half-width each run reported
    and with bars that would have met the calibration goal within their own round: 1.96 x the
    round's held-out CV times 1 (exact) and 2 (the goal's upper end)."""
    by_case = {}
    for (round_, size, scene), c in cases.items():
        if (round_, size, scene) not in EXCLUDE:
            by_case.setdefault((size, scene), {})[round_] = c
    totals = {"reported": [0, 0], "calibration 1": [0, 0], "calibration 2": [0, 0]}
    for (size, scene), rounds in sorted(by_case.items()):
        for a, ca in sorted(rounds.items()):
            held = ca["held-out"]
            cv = st.stdev(held) / st.mean(held)
            for b, cb in sorted(rounds.items()):
                if a == b:
                    continue
                other = st.median(cb["held-out"])
                cells = []
                for name, halves in (("reported", ca["half"]),
                                     ("calibration 1", [1.96 * cv] * len(held)),
                                     ("calibration 2", [2 * 1.96 * cv] * len(held))):
                    hits = sum(abs(x - other) <= h * x for x, h in zip(held, halves))
                    totals[name][0] += hits
                    totals[name][1] += len(held)
                    cells.append(f"{name} {hits}/{len(held)}")
                print(f"{size} scene {scene}: {a} runs against the median of {b} "
                      f"({(other / st.median(held) - 1) * 100:+.1f}%): " + ", ".join(cells))
    print("held-out runs holding another round's median:",
          ", ".join(f"{k} {h}/{n} ({h / n * 100:.0f}%)" for k, (h, n) in totals.items() if n))


if __name__ == "__main__":
    main(sys.argv[1:])
