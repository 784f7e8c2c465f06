"""Experiment 30's table: each learned single prediction replaced by constant
velocity's for the agents whose last observed step is under T, from review logs.

usage: python3 30-still.py RUN_DIR CAMERA [CAMERA ...]
RUN_DIR holds `CAMERA/review/CAMERA.mcap` and `CAMERA_bench.mcap` (as `rdb
report --run mM/CAMERA` writes them, experiment 29's `/tmp/rep29/m1`). Prints,
per protocol and model, the ADE / FDE at 12 steps of each camera and their
average for each T (metres per step on the benchmark, normalised pixels on the
paper protocol); T = 0 is the logged prediction. Scores as 23-review.py does.
Needs the `mcap` package (tests/interop/requirements.txt).
"""
import importlib.util
import math
import sys
from pathlib import Path

HERE = Path(__file__).parent
spec = importlib.util.spec_from_file_location("review", HERE / "23-review.py")
review = importlib.util.module_from_spec(spec)
spec.loader.exec_module(review)

THRESHOLDS = {
    "paper": [0.0, 0.0025, 0.005, 0.01, 0.02],
    "benchmark": [0.0, 0.02, 0.04, 0.08, 0.12, 0.16, 0.2, 0.3],
}
LEARNED = ["rdb", "b_lstm"]


def last_step(d: dict) -> float:
    """The length of the agent's last observed step, 0 if it has no two observed points."""
    obs = [o for o in d["observed"] if o is not None]
    return math.dist(obs[-1], obs[-2]) if len(obs) >= 2 else 0.0


def scores(preds: dict, model: str, threshold: float) -> tuple[float, float]:
    """`model`'s ADE / FDE with CV's single prediction for the agents under `threshold`."""
    cv = preds["const_vel"]
    means = {k: (cv[k]["mean"] if last_step(d) < threshold else d["mean"])
             for k, d in preds[model].items()}
    return review.score(preds[model], means)


def main() -> None:
    run, cameras = Path(sys.argv[1]), sys.argv[2:]
    print("| protocol | model | T | " + " | ".join(cameras) + " | average |")
    print("|---|---|---|" + "---|" * (len(cameras) + 1))
    for protocol, suffix in (("paper", ""), ("benchmark", "_bench")):
        logs = [review.predictions(run / c / "review" / f"{c}{suffix}.mcap") for c in cameras]
        for model in LEARNED:
            for t in THRESHOLDS[protocol]:
                each = [scores(p, model, t) for p in logs]
                mean = [sum(s[i] for s in each) / len(each) for i in (0, 1)]
                cells = [f"{a:.3f} / {f:.3f}" for a, f in each + [mean]]
                print(f"| {protocol} | `{model}` | {t:g} | " + " | ".join(cells) + " |")
        each = [review.score(p["const_vel"], {k: d["mean"] for k, d in p["const_vel"].items()}) for p in logs]
        mean = [sum(s[i] for s in each) / len(each) for i in (0, 1)]
        cells = [f"{a:.3f} / {f:.3f}" for a, f in each + [mean]]
        print(f"| {protocol} | `const_vel` | | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
