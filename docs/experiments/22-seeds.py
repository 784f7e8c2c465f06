"""Experiment 22's table: one fold's metrics.json at several seeds, side by side.

usage: python3 22-seeds.py FOLD RUN_DIR...   (each RUN_DIR holds a metrics.json)
"""
import json
import statistics
import sys
from pathlib import Path

ROWS = [
    ("paper", "12", "rdb@mean"),
    ("paper", "12", "b_lstm@mean"),
    ("paper", "12", "rdb@best20"),
    ("benchmark", "12", "rdb@mean"),
    ("benchmark", "12", "b_lstm@mean"),
    ("benchmark", "12", "rdb@best20"),
    ("benchmark", "12", "b_lstm@best20"),
]


def main() -> None:
    fold, runs = sys.argv[1], [Path(p) for p in sys.argv[2:]]
    metrics = [json.loads((r / "metrics.json").read_text()) for r in runs]
    names = [r.name for r in runs]
    print("| protocol | model | " + " | ".join(names) + " | mean | sd | sd / mean |")
    print("|---|---|" + "---|" * (len(names) + 3))
    for protocol, horizon, model in ROWS:
        ades = [m[protocol][fold][model][horizon]["ade"] for m in metrics]
        cells = [f"{a:.3f}" for a in ades]
        mean = statistics.mean(ades)
        # One run has no spread.
        spread = " - | - |"
        if len(ades) > 1:
            sd = statistics.stdev(ades)
            spread = f" {sd:.3f} | {100 * sd / mean:.0f} % |"
        print(f"| {protocol}, {horizon} | `{model}` | " + " | ".join(cells) + f" | {mean:.3f} |" + spread)
    for protocol in ("paper", "benchmark"):
        wins = sum(
            m[protocol][fold]["rdb@mean"]["12"]["ade"] <= m[protocol][fold]["b_lstm@mean"]["12"]["ade"]
            for m in metrics
        )
        cv = metrics[0][protocol][fold]["const_vel"]["12"]["ade"]
        below_cv = sum(m[protocol][fold]["rdb@mean"]["12"]["ade"] < cv for m in metrics)
        print(f"\n{protocol}: rdb@mean <= b_lstm@mean at {wins} of {len(metrics)} seeds; "
              f"rdb@mean below const_vel ({cv:.3f}) at {below_cv} of {len(metrics)}")


if __name__ == "__main__":
    main()
