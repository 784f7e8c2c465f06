"""Writes docs/viewers/rdb-review.rbl, the Rerun blueprint for a review log,
with rerun-sdk (pinned in tests/interop/requirements.txt): the camera with
every model's predictions projected onto it, the ground plane in 3D, and the
64x64 frames R sees, R's reconstruction and D's imagined next frame.

    .venv/bin/python docs/viewers/make_rerun_blueprint.py

A blueprint applies to recordings of its application id, and Rerun names
an MCAP file's recording after the file, so `open_in_rerun.py` converts a
review log under APPLICATION_ID before it opens it with this blueprint.
"""
import pathlib

import rerun.blueprint as rrb

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "rdb-review.rbl"
APPLICATION_ID = "rdb-review"

# Rerun's MCAP import puts images with frame id "camera" in the frame its
# pinhole (from /camera/calibration) projects onto; views name their frame.
IMAGE_PLANE = "camera_image_plane"
GROUND = "world"


# Every model's predictions are drawn in the same colours (truth green,
# samples orange, single prediction red), so one model is shown at a time:
# RDB's, until another is ticked in the blueprint panel.
SHOWN_MODEL = "rdb"


def frame_view(name: str, entity: str) -> rrb.Spatial2DView:
    """One of the 64x64 images of the review log, filling its view."""
    return rrb.Spatial2DView(
        name=name,
        origin=entity,
        visual_bounds=rrb.VisualBounds2D(x_range=[0, 64], y_range=[0, 64]),
    )


def blueprint() -> rrb.Blueprint:
    camera = rrb.Spatial2DView(
        name="camera and predictions",
        origin="/camera",
        contents=["+ $origin/**", "- $origin/prediction/**", f"+ $origin/prediction/{SHOWN_MODEL}"],
        spatial_information=rrb.archetypes.SpatialInformation(target_frame=IMAGE_PLANE),
    )
    ground = rrb.Spatial3DView(
        name="ground plane",
        origin="/prediction",
        contents=[f"+ $origin/{SHOWN_MODEL}/**"],
        spatial_information=rrb.archetypes.SpatialInformation(target_frame=GROUND),
    )
    frames = rrb.Horizontal(
        frame_view("what R sees (CLAHE 64x64)", "/frames/clahe"),
        frame_view("R's reconstruction", "/r/reconstruction"),
        frame_view("D's imagined next frame", "/d/imagined"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(camera, rrb.Vertical(ground, frames), column_shares=[3, 2]),
        collapse_panels=True,
    )


def view_names() -> list[str]:
    """The names of the blueprint's views (the web-viewer test looks for each)."""
    names = []

    def walk(part) -> None:
        if isinstance(part, rrb.View):
            names.append(part.name)
        for child in getattr(part, "contents", []) if isinstance(part, rrb.Container) else []:
            walk(child)

    walk(blueprint().root_container)
    return names


if __name__ == "__main__":
    blueprint().save(APPLICATION_ID, str(OUT))
    print(OUT)
