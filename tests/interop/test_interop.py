"""The pipeline's files read back with the tools people use: Python's mcap,
Rerun's MCAP importer, pyarrow and polars, and OpenCV's CLAHE."""
import json
import pathlib
import tomllib
import subprocess
import tempfile

import cv2
import numpy as np
import polars as pl
import pyarrow.ipc as ipc
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

ROOT = pathlib.Path(__file__).resolve().parents[2]
_MANIFEST = tomllib.loads((ROOT / "recordings/manifest.toml").read_text())
MANIFEST_LOGS = [e["name"] for e in _MANIFEST["scene"] + _MANIFEST["recording"]]


class JsonDecoderFactory(McapDecoderFactory):
    """mcap ships no JSON decoder: five lines of our own."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


def test_every_default_log_exists(logs_dir):
    names = sorted(p.stem for p in logs_dir.glob("*.mcap"))
    assert names == sorted(MANIFEST_LOGS)


@pytest.mark.parametrize("name", MANIFEST_LOGS)
def test_log_decodes_with_python_mcap(logs_dir, name):
    path = logs_dir / f"{name}.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert {"/camera/image", "/agents", "/agents/overlay"} <= topics
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        scene = meta["scene"]
        for key in ["name", "fps", "width", "height", "homography", "frames_source", "annotation_file", "annotation_sha256"]:
            assert key in scene, key
        assert scene["name"] == name
        attachments = [a.name for a in reader.iter_attachments()]
        assert attachments == ["reference.png"]
        counts = {}
        frames = set()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/agents":
                assert set(decoded) == {"frame", "timestamp_ns", "agents"}
                assert decoded["timestamp_ns"] == message.log_time
                for a in decoded["agents"]:
                    assert set(a) == {"id", "row", "col", "row_norm", "col_norm", "x_m", "y_m"}
                    assert abs(a["row_norm"] * int(scene["height"]) - a["row"]) < 1e-6
                frames.add(decoded["frame"])
            elif channel.topic == "/camera/image":
                assert schema.name in ("foxglove.CompressedImage", "foxglove.RawImage")
                assert len(decoded.data) > 0
            elif channel.topic == "/agents/overlay":
                assert schema.name == "foxglove.ImageAnnotations"
        assert counts["/camera/image"] == counts["/agents"] == len(frames) > 0
        assert scene["frames_source"] == ("recording" if name.startswith("robot") else "rendered")


@pytest.mark.parametrize("name", MANIFEST_LOGS)
def test_rerun_converts_log_with_camera_images(logs_dir, name, tmp_path):
    rrd = tmp_path / f"{name}.rrd"
    subprocess.run(["rerun", "mcap", "convert", str(logs_dir / f"{name}.mcap"), "-o", str(rrd)], check=True, capture_output=True)
    out = subprocess.run(["rerun", "rrd", "print", str(rrd)], check=True, capture_output=True, text=True).stdout
    # pytest keeps the last runs' folders; the logs' .rrd copies fill a gigabyte per run.
    rrd.unlink()
    image_rows = [l for l in out.splitlines() if "/camera/image" in l and ("EncodedImage:blob" in l or "Image:buffer" in l)]
    assert image_rows, out[-2000:]


@pytest.mark.parametrize("name", MANIFEST_LOGS)
def test_tables_read_with_pyarrow_and_polars(tables_dir, name):
    frames_path = tables_dir / f"{name}.frames.arrow"
    agents_path = tables_dir / f"{name}.agents.arrow"
    with open(frames_path, "rb") as f:
        t = ipc.open_file(f).read_all()
    assert t.schema.field("image").type.list_size == 64 * 64 * 3
    assert t.schema.metadata[b"rdb:schema_version"] == b"1"
    img = np.asarray(t.column("image")[0].as_py(), dtype=np.uint8).reshape(64, 64, 3)
    assert img.std() > 5, "a CLAHE frame has contrast"
    df = pl.read_ipc(frames_path)
    assert df.columns == ["scene", "frame", "timestamp_ns", "image"]
    assert df.height == t.num_rows > 0
    assert df["frame"].is_sorted() or df["frame"].n_unique() == df.height
    agents = pl.read_ipc(agents_path)
    assert agents.columns == ["scene", "frame", "timestamp_ns", "id", "row", "col", "row_norm", "col_norm", "x_m", "y_m"]
    assert set(agents["frame"].unique().to_list()) <= set(df["frame"].to_list())
    with open(agents_path, "rb") as f:
        assert ipc.open_file(f).read_all().num_rows == agents.height


def _opencv_clahe(img, clip, tiles):
    c = cv2.createCLAHE(clipLimit=clip, tileGridSize=(tiles, tiles))
    return np.dstack([c.apply(np.ascontiguousarray(img[:, :, k])) for k in range(3)])


@pytest.mark.parametrize("clip,tiles", [(2.0, 4), (2.0, 8), (4.0, 4), (40.0, 8), (1.0, 3)])
@pytest.mark.parametrize("scene", ["eth", "hotel", "univ", "zara01", "zara02"])
def test_clahe_matches_opencv(rdb_bin, scene, clip, tiles, tmp_path):
    ref = cv2.cvtColor(cv2.imread(str(ROOT / "recordings" / "eth_ucy" / scene / "reference.png")), cv2.COLOR_BGR2RGB)
    for size in [(64, 64), (100, 75)]:
        small = cv2.resize(ref, size, interpolation=cv2.INTER_AREA)
        src, dst = tmp_path / "in.png", tmp_path / "out.png"
        cv2.imwrite(str(src), cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
        subprocess.run([str(rdb_bin), "clahe", str(src), str(dst), "--clip-limit", str(clip), "--tiles", str(tiles)], check=True)
        ours = cv2.cvtColor(cv2.imread(str(dst)), cv2.COLOR_BGR2RGB)
        theirs = _opencv_clahe(small, clip, tiles)
        mad = np.abs(ours.astype(int) - theirs.astype(int)).mean()
        assert mad < 1.0, f"{scene} {size} clip {clip} tiles {tiles}: {mad}"


def test_foxglove_layout_is_the_one_its_script_writes():
    """The committed layout is foxglove-sdk's rendering of the script, so it
    is a layout Foxglove's own classes produce (the e2e report test checks
    that every topic it names is in a review log)."""
    import importlib.util

    script = ROOT / "docs" / "viewers" / "make_foxglove_layout.py"
    spec = importlib.util.spec_from_file_location("make_foxglove_layout", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    committed = (ROOT / "docs" / "viewers" / "rdb-review.foxglove.json").read_text()
    assert committed == module.text(), f"run .venv/bin/python {script.relative_to(ROOT)}"
