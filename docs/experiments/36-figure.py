"""Experiment 36's figure: one agent's 100 draws, the first 20 and the 20
that cover them (`rdb_eval::covering`), from a review log written with
`--set eval.samples=100 --set eval.oversample=1`.

usage:
    python3 36-figure.py REVIEW_LOG OUT.png [WINDOW:AGENT ...]

Needs numpy, matplotlib and mcap. Without WINDOW:AGENT it draws two of
the log's agents that walk more than 3 m in the 12 steps: those at the
75th and 90th percentiles of what the covering 20 gain over the first 20
in best-of-20 ADE (the median agent gains nothing: both sets hold a
path near its truth).
"""
import importlib.util
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mcap.reader import make_reader

spec = importlib.util.spec_from_file_location("cov", Path(__file__).with_name("36-covering.py"))
cov = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cov)
H, KEEP = cov.H, cov.KEEP


def agents(log: Path) -> dict:
    out = {}
    with open(log, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=["/prediction/rdb"]):
            d = json.loads(m.data)
            if H in d["horizons"] and all(t is not None for t in d["truth"][:H]):
                out[(d["window_start"], d["agent"])] = d
    return out


def best(s: np.ndarray, t: np.ndarray) -> float:
    return float(np.linalg.norm(s - t[None], axis=2).mean(1).min())


def main() -> None:
    log, out = Path(sys.argv[1]), Path(sys.argv[2])
    p = agents(log)
    if len(sys.argv) > 3:
        keys = [tuple(int(x) for x in a.split(":")) for a in sys.argv[3:]]
    else:
        gain = {}
        for k, d in p.items():
            s, t = np.array(d["samples"])[:, :H], np.array(d["truth"][:H])
            last = [o for o in d["observed"] if o is not None][-1]
            if np.linalg.norm(t[-1] - np.array(last)) > 3.0:
                gain[k] = best(s[:KEEP], t) - best(s[cov.covering(s, KEEP)], t)
        ranked = sorted(gain, key=gain.get)
        keys = [ranked[int(q * len(ranked))] for q in (0.75, 0.9)]
    fig, axes = plt.subplots(1, len(keys), figsize=(6 * len(keys), 4.2))
    for ax, key in zip(np.atleast_1d(axes), keys):
        d = p[key]
        s, t = np.array(d["samples"])[:, :H], np.array(d["truth"][:H])
        obs = np.array([o for o in d["observed"] if o is not None])
        first, kept = s[:KEEP], s[cov.covering(s, KEEP)]
        for x in s:
            ax.plot(x[:, 0], x[:, 1], color="0.85", lw=0.8, zorder=1)
        for x in first:
            ax.plot(x[:, 0], x[:, 1], color="tab:blue", lw=1.2, alpha=0.8, zorder=2)
        for x in kept:
            ax.plot(x[:, 0], x[:, 1], color="tab:orange", lw=1.2, alpha=0.9, zorder=3)
        ax.plot(obs[:, 0], obs[:, 1], "k.-", lw=1.5, zorder=4)
        ax.plot(t[:, 0], t[:, 1], "k--", lw=2, zorder=4)
        ax.set_title(
            f"window {key[0]}, agent {key[1]}\nbest of 20: "
            f"first 20 {best(first, t):.2f} m, covering 20 {best(kept, t):.2f} m",
            fontsize=10,
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    handles = [
        plt.Line2D([], [], color="0.85", label="100 draws"),
        plt.Line2D([], [], color="tab:blue", label="the first 20"),
        plt.Line2D([], [], color="tab:orange", label="the 20 kept (covering)"),
        plt.Line2D([], [], color="k", marker=".", label="observed"),
        plt.Line2D([], [], color="k", ls="--", label="truth"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main()
