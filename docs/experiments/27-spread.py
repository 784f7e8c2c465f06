"""Experiment 27's tables: each B's samples at each `eval.spread`, from runs' metrics.json.

usage: python3 27-spread.py [--setting NAME] [--single] VALUE:RUN_DIR [VALUE:RUN_DIR ...]
(NAME heads the value column, `spread` unless given: experiment 28 reads
`eval.persistence` runs with it, experiment 29 `b.members` runs; `--single`
adds the single prediction, `@mean`, and constant velocity's row.)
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


def single(ms: list[dict], protocol: str, model: str) -> str:
    """The camera-averaged ADE / FDE of `model`'s single prediction at 12 steps."""
    scores = [m[protocol]["average"][model][STEPS] for m in ms]
    return " / ".join(f"{sum(s[k] for s in scores) / len(scores):.3f}" for k in ("ade", "fde"))


def main() -> None:
    args, setting = sys.argv[1:], "spread"
    if args[:1] == ["--setting"]:
        setting, args = args[1], args[2:]
    with_single = args[:1] == ["--single"]
    args = args[1:] if with_single else args
    runs = [(k, cameras(Path(d))) for k, d in (a.split(":", 1) for a in args)]
    runs.sort(key=lambda r: float(r[0]))
    extra = " single |" if with_single else ""
    print(f"| protocol | model | {setting} |{extra} one rollout | best of 20 | NLL | 2-sigma |")
    print("|---|---|---|" + "---|" * (5 if with_single else 4))
    for protocol in PROTOCOLS:
        for model in MODELS:
            for k, ms in runs:
                a, f, ba, bf, nll, cov = row(ms, protocol, model)
                mean = f" {single(ms, protocol, model + '@mean')} |" if with_single else ""
                print(f"| {protocol} | `{model}` | {k} |{mean} {a:.3f} / {f:.3f} | {ba:.3f} / {bf:.3f} | {nll:.3f} | {100 * cov:.1f} % |")
        if with_single:
            print(f"| {protocol} | `const_vel` | | {single(runs[0][1], protocol, 'const_vel')} | | | | |")


if __name__ == "__main__":
    main()
