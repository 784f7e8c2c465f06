"""Experiment 24's table: each fold at the constant rate and with `b.ground_schedule = "cosine"`.

usage: python3 24-ground-schedule.py FOLD:CONSTANT_RUN_DIR:GROUND_COSINE_RUN_DIR...
(each run dir holds a metrics.json with the fold; 12 steps, ADE / FDE; 2-sigma is
RDB's single prediction's coverage). Prints the benchmark's rows per fold, the
average over the folds given for both protocols, and whether each fold's paper
protocol scores the same in both runs, as it must: the schedule of the Bs in
metres changes no B in pixels.
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb@mean", "b_lstm@mean", "rdb@best20", "b_lstm@best20"]
ANCHORS = ["const_vel", "cv_sampled@best20"]


def score(m: dict, protocol: str, fold: str, model: str) -> tuple[float, float]:
    s = m[protocol][fold][model]["12"]
    return s["ade"], s["fde"]


def pair(a: tuple[float, float]) -> str:
    return f"{a[0]:.3f} / {a[1]:.3f}"


def main() -> None:
    folds = []
    for arg in sys.argv[1:]:
        fold, constant, cosine = arg.split(":")
        runs = [json.loads((Path(d) / "metrics.json").read_text()) for d in (constant, cosine)]
        folds.append((fold, runs))
    head = " | ".join(f"`{m}` constant → cosine" for m in MODELS)
    print(f"| fold | {head} | `const_vel` | `cv_sampled@best20` | 2-sigma constant → cosine |")
    print("|---|" + "---|" * (len(MODELS) + 3))
    for fold, runs in folds:
        cells = [" → ".join(pair(score(r, "benchmark", fold, m)) for r in runs) for m in MODELS]
        anchors = [pair(score(runs[0], "benchmark", fold, a)) for a in ANCHORS]
        cover = " → ".join(
            f"{100 * r['benchmark'][fold]['rdb@mean']['12']['coverage_2sigma']:.1f} %" for r in runs
        )
        print(f"| {fold} | " + " | ".join(cells + anchors) + f" | {cover} |")
    print()
    print(f"average of {len(folds)} folds:")
    print("| protocol | model | constant | cosine in metres |")
    print("|---|---|---|---|")
    for protocol in ("paper", "benchmark"):
        for model in MODELS + ANCHORS:
            cols = []
            for k in range(2):
                got = [score(runs[k], protocol, fold, model) for fold, runs in folds]
                cols.append(tuple(sum(g[i] for g in got) / len(got) for i in range(2)))
            print(f"| {protocol} | `{model}` | {pair(cols[0])} | {pair(cols[1])} |")
    same = [fold for fold, runs in folds if runs[0]["paper"][fold] == runs[1]["paper"][fold]]
    print(f"\npaper protocol identical in both runs on {len(same)} of {len(folds)} folds: {same}")


if __name__ == "__main__":
    main()
