"""Experiment 23's fold table: each fold's metrics.json at the constant rate and with `b.schedule = "cosine"`.

usage: python3 23-schedule.py FOLD:CONSTANT_RUN_DIR:COSINE_RUN_DIR...
(each run dir holds a metrics.json; 12 steps, ADE, RDB's coverage is its single prediction's)
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb@mean", "b_lstm@mean", "rdb@best20", "b_lstm@best20"]


def ade(m: dict, protocol: str, fold: str, model: str) -> float:
    return m[protocol][fold][model]["12"]["ade"]


def main() -> None:
    print("| fold | protocol | " + " | ".join(f"`{m}` constant / cosine" for m in MODELS)
          + " | `const_vel` | `rdb@mean` 2-sigma constant / cosine |")
    print("|---|---|" + "---|" * (len(MODELS) + 2))
    for arg in sys.argv[1:]:
        fold, constant, cosine = arg.split(":")
        runs = [json.loads((Path(d) / "metrics.json").read_text()) for d in (constant, cosine)]
        for protocol in ("paper", "benchmark"):
            cells = [" / ".join(f"{ade(r, protocol, fold, m):.3f}" for r in runs) for m in MODELS]
            cv = ade(runs[0], protocol, fold, "const_vel")
            cover = " / ".join(
                f"{100 * r[protocol][fold]['rdb@mean']['12']['coverage_2sigma']:.1f} %" for r in runs
            )
            print(f"| {fold} | {protocol} | " + " | ".join(cells) + f" | {cv:.3f} | {cover} |")


if __name__ == "__main__":
    main()
