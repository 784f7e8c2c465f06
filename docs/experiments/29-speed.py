"""Experiment 29's table by speed: the single predictions' ADE in metres at 12
steps, by the agent's last observed speed, read from runs' review logs.

usage: python3 29-speed.py CAMERA RUN_DIR [RUN_DIR ...]
Each RUN_DIR holds `CAMERA/review/CAMERA_bench.mcap` (as `rdb report --run
mM/CAMERA` writes it). Scores the agents with all 12 future positions, as
metrics.json's benchmark ADE does; a step is 0.4 s. Needs the `mcap` package
(tests/interop/requirements.txt).
"""
import collections
import json
import math
import sys
from pathlib import Path

from mcap.reader import make_reader

MODELS = ["rdb", "b_lstm", "const_vel"]
BANDS = [(0.0, 0.2), (0.2, 0.5), (0.5, 1.0), (1.0, math.inf)]
STEP_S = 0.4


def agents(log: Path) -> dict:
    """{(window_start, agent): {model: (observed, truth, mean)}} of the fully observed futures."""
    out = collections.defaultdict(dict)
    with open(log, "rb") as f:
        topics = [f"/prediction/{m}" for m in MODELS]
        for _, _, msg in make_reader(f).iter_messages(topics=topics):
            d = json.loads(msg.data)
            if 12 not in d["horizons"] or None in d["truth"]:
                continue
            mean = d["mean"] if isinstance(d["mean"], list) else json.loads(d["mean"])
            out[(d["window_start"], d["agent"])][d["model"]] = (d["observed"], d["truth"], mean)
    return out


def ade(path, truth) -> float:
    return sum(math.dist(p, t) for p, t in zip(path, truth)) / len(truth)


def main() -> None:
    camera, runs = sys.argv[1], sys.argv[2:]
    print("| run | speed (m/s) | agents | " + " | ".join(f"`{m}@mean`" for m in MODELS) + " |")
    print("|---|---|---|" + "---|" * len(MODELS))
    for run in runs:
        found = agents(Path(run) / camera / "review" / f"{camera}_bench.mcap")
        total = len(found)
        for lo, hi in BANDS:
            band = [a for a in found.values()
                    if lo <= math.dist(*a["rdb"][0][-2:]) / STEP_S < hi]
            if not band:
                continue
            scores = [sum(ade(a[m][2], a[m][1]) for a in band) / len(band) for m in MODELS]
            share = f"{len(band)} ({100 * len(band) / total:.0f} %)"
            print(f"| {Path(run).name} | {lo:g}-{hi:g} | {share} | " + " | ".join(f"{s:.3f}" for s in scores) + " |")


if __name__ == "__main__":
    main()
