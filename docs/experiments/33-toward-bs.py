"""Experiment 33's second table: how far RDB's single prediction in metres
lies from B(s)'s and from constant velocity's, read from runs' review logs.

usage:
    python3 33-toward-bs.py VALUE:RUN_DIR...

Each RUN_DIR holds one report run per camera (`hotel/`, `eth/`), each with
its `review/<camera>_bench.mcap`. For every agent scored at 12 steps, the
mean over the 12 steps of the distance between two models' single
predictions (`mean` in the log); the table averages the agents of each
camera, then the cameras. A B whose scene inputs stopped mattering would
put RDB on B(s)'s path (distance 0).
"""
import importlib.util
import math
import sys
from pathlib import Path

spec = importlib.util.spec_from_file_location("review", Path(__file__).with_name("23-review.py"))
review = importlib.util.module_from_spec(spec)
spec.loader.exec_module(review)

H = review.HORIZON


def apart(a: dict, b: dict) -> float:
    """Mean over the steps of the distance between two single predictions."""
    return sum(math.dist(p, q) for p, q in zip(a["mean"][:H], b["mean"][:H])) / H


def camera(run: Path) -> tuple[float, float, float, float]:
    """RDB's ADE, its distance to B(s)'s and to CV's path, and B(s)'s to CV's."""
    log = next((run / "review").glob("*_bench.mcap"))
    p = review.predictions(log)
    keys = [k for k, d in p["rdb"].items() if review.scored(d)]
    rdb = {k: p["rdb"][k] for k in keys}
    ade, _ = review.score(rdb, {k: d["mean"] for k, d in rdb.items()})
    to_bs = sum(apart(rdb[k], p["b_lstm"][k]) for k in keys) / len(keys)
    to_cv = sum(apart(rdb[k], p["const_vel"][k]) for k in keys) / len(keys)
    bs_cv = sum(apart(p["b_lstm"][k], p["const_vel"][k]) for k in keys) / len(keys)
    return ade, to_bs, to_cv, bs_cv


def main() -> None:
    print("| value | camera | `rdb@mean` ADE | RDB to B(s) | RDB to CV | B(s) to CV |")
    print("|---|---|---|---|---|---|")
    for arg in sys.argv[1:]:
        value, run = arg.split(":", 1)
        rows = []
        for cam in sorted(p for p in Path(run).iterdir() if (p / "review").is_dir()):
            rows.append(camera(cam))
            print(f"| {value} | {cam.name} | " + " | ".join(f"{x:.3f}" for x in rows[-1]) + " |")
        mean = [sum(c) / len(rows) for c in zip(*rows)]
        print(f"| {value} | **mean** | " + " | ".join(f"{x:.3f}" for x in mean) + " |")


if __name__ == "__main__":
    main()
