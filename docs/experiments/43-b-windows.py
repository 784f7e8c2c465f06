"""Experiment 43's table: the drawn robot fold's learned models, ADE / FDE
at step 32 from each run's metrics.json, and RDB's single prediction over
B(s)'s.

usage:
    python3 43-b-windows.py LABEL:RUN_DIR...

Each RUN_DIR is `rdb report --task robot-drawn --fold robot_drawn128_acw`
(the run's one robot fold is read). B(s, c) columns show "–" in runs
that did not train it.
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb@mean", "b_lstm@mean", "b_s_c@mean", "rdb@best20", "b_lstm@best20", "still"]


def main() -> None:
    print("| run | " + " | ".join(f"`{m}`" for m in MODELS) + " | `rdb@mean` / `b_lstm@mean` |")
    print("|---|" + "---|" * (len(MODELS) + 1))
    for arg in sys.argv[1:]:
        label, run = arg.split(":", 1)
        folds = json.loads((Path(run) / "metrics.json").read_text())["robot"]
        (_, m), = ((f, v) for f, v in folds.items() if f != "average")
        cell = lambda k: f"{m[k]['32']['ade']:.3f} / {m[k]['32']['fde']:.3f}" if k in m else "–"
        ratio = m["rdb@mean"]["32"]["ade"] / m["b_lstm@mean"]["32"]["ade"]
        print(f"| {label} | " + " | ".join(cell(k) for k in MODELS) + f" | {ratio:.2f} |")


if __name__ == "__main__":
    main()
