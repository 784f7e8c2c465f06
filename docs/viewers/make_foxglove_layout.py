"""Writes docs/viewers/rdb-review.foxglove.json, the Foxglove layout for a
review log, with foxglove-sdk's layout classes (pinned in
tests/interop/requirements.txt): the camera with the agents' and the
predictions' overlays, the ground plane in 3D, and the running score.

    .venv/bin/python docs/viewers/make_foxglove_layout.py

The interop tests check that the committed file is what this script writes,
and the end-to-end report test that every topic it names is in a review log.
"""
import json
import pathlib

import foxglove.layouts as fl

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "rdb-review.foxglove.json"

# The models drawn: RDB, the paper's B-LSTM and constant velocity.
MODELS = ["rdb", "b_lstm", "const_vel"]


def layout() -> fl.Layout:
    overlays = ["/agents/overlay"] + [f"/prediction/{m}/overlay" for m in MODELS]
    camera = fl.ImagePanel(
        config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(
                image_topic="/camera/image",
                annotations={t: fl.ImageAnnotationSettings(visible=True) for t in overlays},
            ),
        ),
    )
    world = ["/agents/world", "/prediction/rdb/world"]
    ground = fl.ThreeDeePanel(
        config=fl.ThreeDeeConfig(
            topics={t: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for t in world},
        ),
    )
    score = fl.PlotPanel(
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=f'/metrics{{kind=="window"}}{{model=="{m}"}}.running_ade', enabled=True)
                for m in MODELS
            ],
        ),
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=2, content=camera),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[fl.SplitItem(content=ground), fl.SplitItem(content=score)],
                    ),
                ),
            ],
        ),
    )


def text() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    OUT.write_text(text())
    print(f"wrote {OUT}")
