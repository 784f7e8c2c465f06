"""Two five-fold runs side by side: the single prediction, the best of 20 and
the calibration of RDB per fold and protocol at 12 steps, and how many folds
RDB's single prediction is at least as good as B(s)'s ("the scene modules help").

usage: python3 32-compare.py BEFORE_RUN_DIR AFTER_RUN_DIR [MODEL,MODEL,...]
(ADE; each run directory holds the metrics.json of `rdb report --fold all`;
the optional third argument replaces the model columns)
"""
import json
import sys
from pathlib import Path

COLUMNS = ["rdb@mean", "b_lstm@mean", "rdb@best20", "const_vel", "cv_sampled@best20"]


def load(run: str) -> dict:
    return json.loads((Path(run) / "metrics.json").read_text())


def cell(m: dict, protocol: str, fold: str, model: str) -> float:
    return m[protocol][fold][model]["12"]["ade"]


def main() -> None:
    before, after = load(sys.argv[1]), load(sys.argv[2])
    columns = sys.argv[3].split(",") if len(sys.argv) > 3 else COLUMNS
    for protocol in ["paper", "benchmark"]:
        folds = sorted(f for f in after[protocol] if f != "average") + ["average"]
        print(f"\n{protocol}, 12 steps, ADE (before -> after)")
        print("| fold | " + " | ".join(columns) + " | rdb 2-sigma | rdb NLL |")
        print("|---|" + "---|" * (len(columns) + 2))
        helps = [0, 0]
        for fold in folds:
            cells = []
            for model in columns:
                a, b = cell(before, protocol, fold, model), cell(after, protocol, fold, model)
                cells.append(f"{a:.3f} -> {b:.3f}" if abs(a - b) > 5e-4 else f"{a:.3f}")
            cover = [100 * m[protocol][fold]["rdb"]["12"]["coverage_2sigma"] for m in (before, after)]
            nll = [m[protocol][fold]["rdb"]["12"]["nll"] for m in (before, after)]
            print(f"| {fold} | " + " | ".join(cells)
                  + f" | {cover[0]:.0f} % -> {cover[1]:.0f} % | {nll[0]:.2f} -> {nll[1]:.2f} |")
            if fold != "average":
                for k, m in enumerate((before, after)):
                    helps[k] += cell(m, protocol, fold, "rdb@mean") <= cell(m, protocol, fold, "b_lstm@mean")
        print(f"folds where rdb@mean <= b_lstm@mean: {helps[0]} -> {helps[1]} of {len(folds) - 1}")


if __name__ == "__main__":
    main()
