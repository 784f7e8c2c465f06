"""The five-fold table of docs/report.md and the README, from one run's metrics.json.

usage: python3 24-five-folds.py RUN_DIR
(ADE / FDE per fold and protocol; 2-sigma is RDB's one-rollout coverage)
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb", "rdb@mean", "rdb@best20", "b_lstm@mean", "const_vel", "cv_sampled@best20"]
ROWS = [("paper", "8", "paper, 8"), ("paper", "12", "paper, 12"), ("benchmark", "12", "benchmark, 12 (m)")]


def main() -> None:
    m = json.loads((Path(sys.argv[1]) / "metrics.json").read_text())
    folds = sorted(f for f in m["paper"] if f != "average") + ["average"]
    print("| fold | protocol | " + " | ".join(MODELS) + " | 2-sigma |")
    print("|---|---|" + "---|" * (len(MODELS) + 1))
    for fold in folds:
        name = "**average of the five folds**" if fold == "average" else fold
        for k, (protocol, steps, label) in enumerate(ROWS):
            s = m[protocol][fold]
            cells = [f"{s[x][steps]['ade']:.3f} / {s[x][steps]['fde']:.3f}" for x in MODELS]
            cover = f"{100 * s['rdb'][steps]['coverage_2sigma']:.0f} %"
            print(f"| {name if k == 0 else ''} | {label} | " + " | ".join(cells) + f" | {cover} |")


if __name__ == "__main__":
    main()
