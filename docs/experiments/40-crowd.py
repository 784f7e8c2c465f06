"""Experiment 40's crowd table: validation runs (one report run per held-out
camera) side by side, per protocol at 12 steps: RDB's and B(s)'s single
prediction, CV, RDB's best of 20 and its 2-sigma coverage, per camera and
averaged over the cameras.

usage: python3 40-crowd.py LABEL:RUNS_DIR...
Each RUNS_DIR holds one `rdb report` run per camera (`RUNS_DIR/CAM/metrics.json`).
"""
import json
import sys
from pathlib import Path

COLUMNS = ["rdb@mean", "b_lstm@mean", "const_vel", "rdb@best20"]


def cameras(runs: Path) -> dict:
    """{protocol: {camera: models}} over every run in the folder."""
    out = {}
    for f in sorted(runs.glob("*/metrics.json")):
        for protocol, by_fold in json.loads(f.read_text()).items():
            for fold, models in by_fold.items():
                if fold != "average":
                    out.setdefault(protocol, {})[fold] = models
    return out


def main() -> None:
    runs = [(label, cameras(Path(d))) for label, d in (a.split(":", 1) for a in sys.argv[1:])]
    for protocol in ("paper", "benchmark"):
        print(f"\n{protocol}, ADE at 12 steps (RDB's coverage_2sigma last)")
        print("| run | camera | " + " | ".join(f"`{c}`" for c in COLUMNS) + " | coverage |")
        print("|---|---|" + "---|" * (len(COLUMNS) + 1))
        for label, by_protocol in runs:
            cams = by_protocol[protocol]
            rows = {cam: [m[c]["12"]["ade"] for c in COLUMNS] + [m["rdb"]["12"]["coverage_2sigma"]]
                    for cam, m in cams.items()}
            rows["average"] = [sum(r[i] for r in rows.values()) / len(rows) for i in range(len(COLUMNS) + 1)]
            for cam, r in rows.items():
                digits = 4 if protocol == "paper" else 3
                cells = [f"{v:.{digits}f}" for v in r[:-1]] + [f"{100 * r[-1]:.1f} %"]
                print(f"| {label} | {cam} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
