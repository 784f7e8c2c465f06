"""Experiment 27's tables: each B's samples at each `eval.spread`, from runs' metrics.json.

usage: python3 27-spread.py [--setting NAME] VALUE:RUN_DIR [VALUE:RUN_DIR ...]
(NAME heads the value column, `spread` unless given: experiment 28 reads
`eval.persistence` runs with it.)
Each RUN_DIR is a report run (its metrics.json, or one per camera below it).
Prints, per protocol and model at 12 steps, the camera-averaged one rollout
(ADE / FDE), best of 20 (ADE / FDE), negative log-likelihood of the truth
under the samples' Gaussian and its 2-sigma coverage, one row per spread.
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb", "b_lstm"]
PROTOCOLS = ["paper", "benchmark"]
STEPS = "12"


def cameras(run: Path) -> list[dict]:
    """Each camera's scores at 12 steps: a run's own average, or one per sub-run."""
    files = [run / "metrics.json"] if (run / "metrics.json").exists() else sorted(run.glob("*/metrics.json"))
    return [json.loads(f.read_text()) for f in files]


def row(ms: list[dict], protocol: str, model: str) -> list[float]:
    """The camera-averaged one rollout, best of 20, NLL and coverage."""
    def mean(key, name):
        vals = [m[protocol]["average"][name][STEPS][key] for m in ms]
        return sum(vals) / len(vals)
    best = f"{model}@best20"
    return [mean("ade", model), mean("fde", model), mean("ade", best), mean("fde", best),
            mean("nll", model), mean("coverage_2sigma", model)]


def main() -> None:
    args, setting = sys.argv[1:], "spread"
    if args[:1] == ["--setting"]:
        setting, args = args[1], args[2:]
    runs = [(k, cameras(Path(d))) for k, d in (a.split(":", 1) for a in args)]
    runs.sort(key=lambda r: float(r[0]))
    print(f"| protocol | model | {setting} | one rollout | best of 20 | NLL | 2-sigma |")
    print("|---|---|---|---|---|---|---|")
    for protocol in PROTOCOLS:
        for model in MODELS:
            for k, ms in runs:
                a, f, ba, bf, nll, cov = row(ms, protocol, model)
                print(f"| {protocol} | `{model}` | {k} | {a:.3f} / {f:.3f} | {ba:.3f} / {bf:.3f} | {nll:.3f} | {100 * cov:.1f} % |")


if __name__ == "__main__":
    main()
