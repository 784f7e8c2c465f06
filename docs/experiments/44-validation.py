"""Experiment 44's table: each setting of the drawn robot fold scored on the
validation configuration and on the test, ADE at step 32 from each run's
metrics.json.

usage:
    python3 44-validation.py LABEL:VALIDATION_RUN_DIR[:TEST_RUN_DIR]...

Each run dir holds one robot fold's report (`rdb report --task robot-drawn
--fold robot_drawn128_val`, or `..._acw`); the run's one robot fold is read.
A setting never run on the test shows "–" there. The `rdb` columns are the
scene-reading B's, whatever `b.inputs` names it (`b_s_h` for `"s,h"`).
"""
import json
import sys
from pathlib import Path

MODELS = ["rdb@mean", "b_lstm@mean", "rdb@best20", "b_lstm@best20"]
# Every model of a robot report that is not the scene-reading B.
OTHERS = {"b_lstm", "const_vel", "linear", "still", "cv_sampled"}


def fold(run: str) -> dict:
    folds = json.loads((Path(run) / "metrics.json").read_text())["robot"]
    ((_, m),) = ((f, v) for f, v in folds.items() if f != "average")
    return m


def cells(m: dict) -> list:
    (scene_b,) = (k for k in m if "@" not in k and k not in OTHERS)
    ade = lambda k: m[k.replace("rdb", scene_b, 1)]["32"]["ade"]
    return [f"{ade(k):.3f}" for k in MODELS] + [f"{ade('rdb@mean') / ade('b_lstm@mean'):.2f}"]


def main() -> None:
    heads = [f"`{m}`" for m in MODELS] + ["RDB / B(s)"]
    print("| setting | " + " | ".join(f"val {h}" for h in heads) + " | " + " | ".join(f"test {h}" for h in heads) + " |")
    print("|---|" + "---|" * (2 * len(heads)))
    for arg in sys.argv[1:]:
        label, val, *test = arg.split(":", 2)
        tested = cells(fold(test[0])) if test else ["–"] * (len(MODELS) + 1)
        print(f"| {label} | " + " | ".join(cells(fold(val)) + tested) + " |")


if __name__ == "__main__":
    main()
