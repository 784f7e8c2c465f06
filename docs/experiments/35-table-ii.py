"""Experiment 35's Table II: B(s), B(s, l), B(s, h) and B(s, l, h) (RDB) per
fold and protocol at 12 steps, from report runs' metrics.json.

usage: python3 35-table-ii.py RUN_DIR
RUN_DIR is a report run (its metrics.json holds every fold) or a folder of
runs, one per camera (each `*/metrics.json`, as the validation folds are
reported). Prints the single prediction (`@mean`) and the best of 20's ADE,
and for each scene-reading variant on how many folds it is at least as good
as B(s) ("the scene modules help").
"""
import json
import sys
from pathlib import Path

VARIANTS = [("b_lstm", "B(s)"), ("b_s_l", "B(s, l)"), ("b_s_h", "B(s, h)"), ("rdb", "B(s, l, h) = RDB")]
STEPS = "12"


def folds(run: Path) -> dict:
    """{fold: {protocol: models}} from one metrics.json or one per camera."""
    files = [run / "metrics.json"] if (run / "metrics.json").exists() else sorted(run.glob("*/metrics.json"))
    out = {}
    for f in files:
        m = json.loads(f.read_text())
        for protocol, by_fold in m.items():
            if protocol not in ("paper", "benchmark"):
                continue
            for fold, models in by_fold.items():
                if fold != "average":
                    out.setdefault(fold, {})[protocol] = models
    return out


def main() -> None:
    by_fold = folds(Path(sys.argv[1]))
    names = sorted(by_fold)
    for pick in ("@mean", "@best20"):
        for protocol in ("paper", "benchmark"):
            print(f"\n{protocol}, `{pick}` ADE at {STEPS} steps")
            print("| fold | " + " | ".join(label for _, label in VARIANTS) + " | `const_vel` |")
            print("|---|" + "---|" * (len(VARIANTS) + 1))
            wins = {v: 0 for v, _ in VARIANTS}
            sums = {v: 0.0 for v, _ in VARIANTS + [("const_vel", "")]}
            for fold in names:
                m = by_fold[fold][protocol]
                ade = {v: m[v + pick][STEPS]["ade"] for v, _ in VARIANTS}
                ade["const_vel"] = m["const_vel"][STEPS]["ade"]
                for v in ade:
                    sums[v] += ade[v]
                for v, _ in VARIANTS[1:]:
                    wins[v] += ade[v] <= ade["b_lstm"]
                print(f"| {fold} | " + " | ".join(f"{ade[v]:.4f}" for v, _ in VARIANTS)
                      + f" | {ade['const_vel']:.4f} |")
            n = len(names)
            print("| **average** | " + " | ".join(f"**{sums[v] / n:.4f}**" for v, _ in VARIANTS)
                  + f" | {sums['const_vel'] / n:.4f} |")
            print("| at least B(s) | | " + " | ".join(f"{wins[v]}/{n}" for v, _ in VARIANTS[1:]) + " | |")


if __name__ == "__main__":
    main()
