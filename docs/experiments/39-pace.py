"""Experiment 39's table: the single prediction walked at constant velocity's
pace, computed from runs' review logs (no retraining, no new report).

usage:
    python3 39-pace.py RUN_DIR...

Each RUN_DIR is one report run of a held-out camera (its `review/` holds
`<camera>.mcap` and `<camera>_bench.mcap`). For every model's single
prediction (`mean` in the log), with o the agent's last observed position,
g its path and c constant velocity's:

- `whole`: g scaled about o by |c_12 - o| / |g_12 - o|, so that it ends as
  far from o as CV's path and keeps its own shape;
- `step`: each step's g_s scaled about o to |c_s - o|, B's direction at CV's
  distance;
- `half`: the midpoint of g and `whole`.

Scoring is 23-review.py's (docs/report.md's rule for each protocol).
"""
import importlib.util
import math
import sys
from pathlib import Path

spec = importlib.util.spec_from_file_location("review", Path(__file__).with_name("23-review.py"))
review = importlib.util.module_from_spec(spec)
spec.loader.exec_module(review)

H = review.HORIZON


def scaled(o, p, k):
    return [o[0] + k * (p[0] - o[0]), o[1] + k * (p[1] - o[1])]


def ratio(o, g, c):
    lg = math.dist(g, o)
    return math.dist(c, o) / lg if lg > 1e-6 else 0.0


def paced(d: dict, cv: dict, how: str) -> list:
    o = [x for x in d["observed"] if x is not None][-1]
    g, c = d["mean"][:H], cv["mean"][:H]
    if how == "whole":
        k = ratio(o, g[-1], c[-1])
        return [scaled(o, p, k) for p in g]
    if how == "step":
        return [scaled(o, p, ratio(o, p, q)) for p, q in zip(g, c)]
    w = paced(d, cv, "whole")
    return [[(p[0] + q[0]) / 2, (p[1] + q[1]) / 2] for p, q in zip(g, w)]


def main() -> None:
    print("| camera | protocol | model | single | `whole` | `step` | `half` | `const_vel` |")
    print("|---|---|---|---|---|---|---|---|")
    for run in map(Path, sys.argv[1:]):
        for log in sorted((run / "review").glob("*.mcap")):
            protocol = "benchmark (m)" if log.stem.endswith("_bench") else "paper"
            p = review.predictions(log)
            cv = p["const_vel"]
            for m in ["rdb", "b_lstm"]:
                preds = {k: d for k, d in p[m].items() if k in cv}
                cells = [review.score(preds, {k: d["mean"] for k, d in preds.items()})]
                cells += [review.score(preds, {k: paced(d, cv[k], h) for k, d in preds.items()})
                          for h in ["whole", "step", "half"]]
                cells.append(review.score(preds, {k: cv[k]["mean"] for k in preds}))
                print(f"| {run.name} | {protocol} | `{m}` | "
                      + " | ".join(f"{a:.4f} / {f:.4f}" for a, f in cells) + " |")


if __name__ == "__main__":
    main()
