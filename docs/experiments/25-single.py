"""Experiment 25's table, read from runs' review logs: which single prediction
a learned model's 20 samples and its greedy path give the lowest error.

usage:
    python3 25-single.py FOLD:RUN_DIR...

For each protocol's log (`review/<fold>.mcap`, `review/<fold>_bench.mcap`)
and each learned model, the ADE / FDE at 12 steps of: the greedy path (the
report's `@mean`), the first sample (the paper's one stochastic rollout),
the mean of the samples, their per-step geometric median, and the midpoint
of the greedy path and the samples' mean. Scoring is experiment 23's
(`23-review.py`), so the greedy column is metrics.json's `@mean` at 12 steps.
The last line of each table averages the folds given.
"""
import importlib.util
import sys
from pathlib import Path

spec = importlib.util.spec_from_file_location("review", Path(__file__).with_name("23-review.py"))
review = importlib.util.module_from_spec(spec)
spec.loader.exec_module(review)

LEARNED = ["rdb", "b_lstm"]
H = review.HORIZON


def mean_of(paths: list) -> list:
    return [[sum(p[s][i] for p in paths) / len(paths) for i in range(2)] for s in range(H)]


def geometric_median(points: list, iters: int = 50) -> list:
    """Weiszfeld's iteration from the mean: the point of least summed distance."""
    m = [sum(p[i] for p in points) / len(points) for i in range(2)]
    for _ in range(iters):
        w = [1.0 / max(review.math.dist(p, m), 1e-12) for p in points]
        m = [sum(wi * p[i] for wi, p in zip(w, points)) / sum(w) for i in range(2)]
    return m


RULES = {
    "greedy (`@mean`)": lambda d: d["mean"][:H],
    "first sample": lambda d: d["samples"][0][:H],
    "samples' mean": lambda d: mean_of(d["samples"]),
    "samples' median": lambda d: [geometric_median([p[s] for p in d["samples"]]) for s in range(H)],
    "greedy + mean, halved": lambda d: [
        [(g[i] + m[i]) / 2 for i in range(2)] for g, m in zip(d["mean"][:H], mean_of(d["samples"]))
    ],
}


def main(runs: list[tuple[str, Path]]) -> None:
    for suffix, name in (("", "paper"), ("_bench", "benchmark")):
        print(f"\n{name}, {H} steps, ADE / FDE")
        print("| fold | model | " + " | ".join(RULES) + " |")
        print("|---|---|" + "---|" * len(RULES))
        totals = {}
        for fold, run in runs:
            per_model = review.predictions(run / "review" / f"{fold}{suffix}.mcap")
            for m in LEARNED + ["const_vel"]:
                preds = per_model[m]
                rules = RULES if m in LEARNED else {"greedy (`@mean`)": RULES["greedy (`@mean`)"]}
                cells = []
                for rule, f in RULES.items():
                    if rule not in rules:
                        cells.append("")
                        continue
                    ade, fde = review.score(preds, {k: f(d) for k, d in preds.items()})
                    t = totals.setdefault((m, rule), [0.0, 0.0, 0])
                    t[0], t[1], t[2] = t[0] + ade, t[1] + fde, t[2] + 1
                    cells.append(f"{ade:.3f} / {fde:.3f}")
                print(f"| {fold} | `{m}` | " + " | ".join(cells) + " |")
        for m in LEARNED + ["const_vel"]:
            cells = [
                f"{t[0] / t[2]:.3f} / {t[1] / t[2]:.3f}" if (t := totals.get((m, r))) else ""
                for r in RULES
            ]
            print(f"| average | `{m}` | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main([(a.split(":")[0], Path(a.split(":", 1)[1])) for a in sys.argv[1:]])
