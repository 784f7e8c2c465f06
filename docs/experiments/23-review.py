"""Experiment 23's tables, read from runs' review logs (`review/<fold>_bench.mcap`
and `review/<fold>.mcap`, as `rdb report` writes them).

usage:
    python3 23-review.py bias FOLD RUN_DIR...      where each model's error
        in metres at the 12th step lies: along the agent's last observed
        heading (its bias: + too far) or across it, and the mean signed
        offset across it (+ to the heading's left in the world's x-y axes),
        over the agents whose last observed step gives a heading (the ADE
        column is theirs, so not metrics.json's)
    python3 23-review.py ensemble FOLD RUN_DIR...  the ADE / FDE of each run,
        and of the mean of every run's single prediction (an ensemble)

Needs the `mcap` package (tests/interop/requirements.txt). Scoring follows
docs/report.md: the benchmark's ADE and FDE are means over the agents with
all 12 future positions; the paper protocol's are per window, the mean over
steps of the mean over the agents scored at that step.
"""
import collections
import json
import math
import sys
from pathlib import Path

from mcap.reader import make_reader

MODELS = ["rdb", "b_lstm", "const_vel"]
HORIZON = 12


def predictions(log: Path) -> dict:
    """{model: {(window_start, agent): message}} of the windows scored at 12 steps."""
    out = {m: {} for m in MODELS}
    with open(log, "rb") as f:
        topics = [f"/prediction/{m}" for m in MODELS]
        for _, _, msg in make_reader(f).iter_messages(topics=topics):
            d = json.loads(msg.data)
            if HORIZON in d["horizons"]:
                out[d["model"]][(d["window_start"], d["agent"])] = d
    return out


def scored(d: dict) -> bool:
    return all(t is not None for t in d["truth"][:HORIZON])


def score(preds: dict, means: dict) -> tuple[float, float]:
    """ADE, FDE of `means` ({key: [step][2]}) against `preds`' truths."""
    first = next(iter(preds.values()))
    if first["protocol"] != "paper":
        errors = [
            [math.dist(m, t) for m, t in zip(means[k][:HORIZON], d["truth"])]
            for k, d in preds.items()
            if scored(d)
        ]
        return (
            sum(sum(e) / len(e) for e in errors) / len(errors),
            sum(e[-1] for e in errors) / len(errors),
        )
    windows = collections.defaultdict(lambda: [[] for _ in range(HORIZON)])
    for k, d in preds.items():
        for s, (m, t) in enumerate(zip(means[k][:HORIZON], d["truth"])):
            if t is not None:
                windows[k[0]][s].append(math.dist(m, t))
    ade = [sum(sum(x) / len(x) if x else 0.0 for x in w) / HORIZON for w in windows.values()]
    fde = [sum(w[-1]) / len(w[-1]) if w[-1] else 0.0 for w in windows.values()]
    return sum(ade) / len(ade), sum(fde) / len(fde)


def ensemble(fold: str, runs: list[Path]) -> None:
    for log in (f"{fold}.mcap", f"{fold}_bench.mcap"):
        per_run = [predictions(r / "review" / log) for r in runs]
        print(f"\n{log}, {HORIZON} steps, ADE / FDE")
        print("| model | " + " | ".join(r.name for r in runs) + f" | mean of the {len(runs)} |")
        print("|---|" + "---|" * (len(runs) + 1))
        for m in MODELS:
            preds = [p[m] for p in per_run]
            keys = set.intersection(*(set(p) for p in preds))
            common = {k: preds[0][k] for k in keys}
            singles = [score(common, {k: p[k]["mean"] for k in keys}) for p in preds]
            mean = {
                k: [[sum(p[k]["mean"][s][i] for p in preds) / len(preds) for i in range(2)]
                    for s in range(HORIZON)]
                for k in keys
            }
            cells = [f"{a:.3f} / {f:.3f}" for a, f in singles + [score(common, mean)]]
            print(f"| `{m}` | " + " | ".join(cells) + " |")


def bias(fold: str, runs: list[Path]) -> None:
    print("| run | model | ADE | along: bias | along: error | across: error | across: mean offset (truth) |")
    print("|---|---|---|---|---|---|---|")
    for r in runs:
        per_model = predictions(r / "review" / f"{fold}_bench.mcap")
        for m in MODELS:
            rows = []
            for d in per_model[m].values():
                obs = [o for o in d["observed"] if o is not None]
                if not scored(d) or len(obs) < 2:
                    continue
                v = [obs[-1][0] - obs[-2][0], obs[-1][1] - obs[-2][1]]
                speed = math.hypot(*v)
                if speed < 0.02:  # Space::min_step on the ground: no heading
                    continue
                u = [v[0] / speed, v[1] / speed]
                frame = lambda p: (  # noqa: E731  (along, across) from the last observed point
                    (p[0] - obs[-1][0]) * u[0] + (p[1] - obs[-1][1]) * u[1],
                    -(p[0] - obs[-1][0]) * u[1] + (p[1] - obs[-1][1]) * u[0],
                )
                (pa, pc), (ta, tc) = frame(d["mean"][HORIZON - 1]), frame(d["truth"][HORIZON - 1])
                ade = sum(math.dist(p, t) for p, t in zip(d["mean"], d["truth"])) / HORIZON
                rows.append((ade, pa - ta, abs(pa - ta), abs(pc - tc), pc, tc))
            n = len(rows)
            mean = [sum(col) / n for col in zip(*rows)]
            print(f"| {r.name} | `{m}` | {mean[0]:.3f} | {mean[1]:+.3f} | {mean[2]:.3f} | "
                  f"{mean[3]:.3f} | {mean[4]:+.3f} (truth {mean[5]:+.3f}) |")


if __name__ == "__main__":
    what, fold, runs = sys.argv[1], sys.argv[2], [Path(p) for p in sys.argv[3:]]
    {"bias": bias, "ensemble": ensemble}[what](fold, runs)
