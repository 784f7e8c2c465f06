"""Experiment 36's validation table: best of 20 from N draws, the first 20 or
the 20 that cover the N best, read from review logs of reports that kept
every draw (`--set eval.samples=100 --set eval.oversample=1`).

usage:
    .venv/bin/python 36-covering.py RUN_DIR...

Each RUN_DIR holds one report run per camera (`hotel/`, `eth/`) with its
`review/<camera>.mcap` (paper protocol) and `review/<camera>_bench.mcap`.
For N in 20, 40, 60, 80, 100 the first N of each agent's 100 draws stand
for a report at `eval.draws = N` (the same sampler, other random numbers),
and the 20 kept are chosen as `rdb_eval::covering` chooses them: the first
draw, then greedy k-medoids on the mean distance between paths. Scores
follow docs/report.md at 12 steps: the benchmark's are means over agents,
the paper protocol's per window (the mean over steps of the mean over the
agents scored at that step). The 2-sigma column is the share of true
positions inside the 2-sigma ellipse of the kept samples' Gaussian (about
their mean), as `rdb`'s coverage in metrics.json; the last row (`100,
all`) is that of all 100 draws.
"""
import collections
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

H = 12
KEEP = 20
MODELS = ["rdb", "b_lstm", "cv_sampled"]


def predictions(log: Path, model: str) -> list[dict]:
    with open(log, "rb") as f:
        msgs = [
            json.loads(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=[f"/prediction/{model}"])
        ]
    return [d for d in msgs if H in d["horizons"]]


def covering(paths: np.ndarray, keep: int) -> list[int]:
    """rdb_eval::covering: paths [n, steps, 2]."""
    n = len(paths)
    if keep >= n:
        return list(range(n))
    d = np.linalg.norm(paths[:, None] - paths[None, :], axis=3).mean(2)
    chosen, nearest = [0], d[0].copy()
    taken = np.zeros(n, bool)
    taken[0] = True
    while len(chosen) < keep:
        gain = np.maximum(nearest[None, :] - d, 0).sum(1)
        gain[taken] = -np.inf
        c = int(np.argmax(gain))
        chosen.append(c)
        taken[c] = True
        nearest = np.minimum(nearest, d[c])
    return chosen


def inside_2sigma(samples: np.ndarray, truth: list) -> tuple[int, int]:
    inside = points = 0
    for k, t in enumerate(truth):
        if t is None:
            continue
        p = samples[:, k]
        c = np.cov(p.T) + 1e-12 * np.eye(2)
        d = np.array(t) - p.mean(0)
        inside += int(d @ np.linalg.solve(c, d) <= 4.0)
        points += 1
    return inside, points


def score(msgs: list[dict], draws: int, cover: bool, keep: int = KEEP):
    """ADE, FDE of the best of `keep`, and the 2-sigma coverage."""
    paper = msgs[0]["protocol"] == "paper"
    agents = []  # (window, step errors of the best-ADE sample, best FDE)
    inside = points = 0
    for d in msgs:
        truth = d["truth"][:H]
        if not paper and any(t is None for t in truth):
            continue
        if paper and truth[-1] is None and all(t is None for t in truth):
            continue
        s = np.array(d["samples"])[:draws, :H]
        kept = s[covering(s, keep)] if cover else s[:keep]
        mask = np.array([t is not None for t in truth])
        t = np.array([x if x is not None else [0.0, 0.0] for x in truth])
        err = np.linalg.norm(kept - t[None], axis=2)
        ade = (err * mask).sum(1) / max(mask.sum(), 1)
        best = err[int(np.argmin(ade))]
        last = int(np.nonzero(mask)[0][-1])
        fde = err[:, -1].min() if (paper and mask[-1]) else (None if paper else err[:, last].min())
        agents.append((d["window_start"], np.where(mask, best, np.nan), fde))
        i, n = inside_2sigma(kept, truth)
        inside, points = inside + i, points + n
    if not paper:
        return (
            np.mean([np.nanmean(e) for _, e, _ in agents]),
            np.mean([f for _, _, f in agents]),
            inside / points,
        )
    windows = collections.defaultdict(list)
    for w, e, f in agents:
        windows[w].append((e, f))
    ades, fdes = [], []
    for rows in windows.values():
        e = np.array([r[0] for r in rows])
        per_step = [np.nanmean(col) if np.any(~np.isnan(col)) else 0.0 for col in e.T]
        ades.append(sum(per_step) / H)
        finals = [r[1] for r in rows if r[1] is not None]
        if finals:
            fdes.append(np.mean(finals))
    return np.mean(ades), np.sum(fdes) / len(windows), inside / points


def main() -> None:
    print("| protocol | model | draws | kept | best of 20 (ADE / FDE) | 2-sigma |")
    print("|---|---|---|---|---|---|")
    for protocol, suffix in [("paper", ""), ("benchmark", "_bench")]:
        for model in MODELS:
            rows = [(20, False), (40, True), (60, True), (80, True), (100, True), (100, None)]
            for draws, cover in rows:
                per_cam = []
                for run in sys.argv[1:]:
                    for cam in sorted(p for p in Path(run).iterdir() if (p / "review").is_dir()):
                        msgs = predictions(cam / "review" / f"{cam.name}{suffix}.mcap", model)
                        if cover is None:
                            per_cam.append(score(msgs, draws, False, keep=draws))
                        else:
                            per_cam.append(score(msgs, draws, cover))
                ade, fde, cov = (float(np.mean(c)) for c in zip(*per_cam))
                kept = "all" if cover is None else ("covering" if cover else "first")
                print(f"| {protocol} | `{model}` | {draws} | {kept} | {ade:.4f} / {fde:.4f} | {100 * cov:.1f} % |")


if __name__ == "__main__":
    main()
