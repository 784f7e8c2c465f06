"""Opens a review log in Rerun's web viewer, in a real headless browser
(Debian's chromium driven by playwright), with the project's blueprint, and
checks from the page itself that it shows what the blueprint promises:

    python tests/interop/rerun_web.py REVIEW_LOG [--screenshot PNG]

- every view of docs/viewers/make_rerun_blueprint.py is on the page (the
  viewer's own state, read through its JS handle), the camera view among them;
- no view reports an error and the page logs no error;
- the predictions are drawn over the camera: the camera view's pixels differ
  from a render of the same log without `/camera/prediction/*`, and what
  differs has the prediction colours.

The log is cut to the six frames around its first prediction, so that the
software rasterizer draws it in seconds. Exits non-zero, naming what is
missing, on any failure.
"""
import argparse
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import os
import urllib.parse

from mcap.reader import make_reader
from mcap.writer import Writer
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "docs" / "viewers"))
import make_rerun_blueprint  # noqa: E402
import open_in_rerun  # noqa: E402

BROWSER_FLAGS = (
    "--no-sandbox --enable-unsafe-swiftshader --use-angle=swiftshader "
    "--disable-background-networking --disable-component-update --disable-sync --no-first-run"
).split()
ON_CAMERA = "/camera/prediction/"
# Truth, sample and mean colours of pipeline/rdb-report/src/review.rs.
PREDICTION_COLOURS = [(40, 220, 90), (250, 170, 40), (230, 40, 60)]
FRAMES_BEFORE = 4


def cut(log: pathlib.Path, out: pathlib.Path, predictions: bool) -> None:
    """The frames around the first prediction drawn on the camera (D's first
    imagined frame follows it); with or without those drawings."""
    with open(log, "rb") as f:
        reader = make_reader(f)
        first = min(m.log_time for _, _, m in reader.iter_messages(
            topics=[c.topic for c in reader.get_summary().channels.values()
                    if c.topic.startswith(ON_CAMERA)]))
        frames = sorted(m.log_time for _, _, m in reader.iter_messages(topics=["/camera/image"]))
        start = min([t for t in frames if t <= first][-1 - FRAMES_BEFORE:] or [first])
        end = min([t for t in frames if t > first] or [first])
        f.seek(0)
        reader = make_reader(f)
        with open(out, "wb") as g:
            w = Writer(g)
            w.start(profile="", library="rdb rerun_web cut")
            schemas, channels = {}, {}
            for schema, ch, m in reader.iter_messages(log_time_order=True):
                keep = start <= m.log_time <= end or ch.topic == "/camera/calibration"
                if not keep or (not predictions and ch.topic.startswith(ON_CAMERA)):
                    continue
                if schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                if ch.id not in channels:
                    channels[ch.id] = w.register_channel(
                        ch.topic, ch.message_encoding, schemas[schema.id], ch.metadata)
                w.add_message(channels[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
            w.finish()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def varint(b: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        c = b[i]
        i += 1
        v |= (c & 0x7F) << shift
        shift += 7
        if c < 0x80:
            return v, i


def fields(b: bytes) -> list[tuple[int, object]]:
    """The (field number, value) pairs of one protobuf message (wire format)."""
    out, i = [], 0
    while i < len(b):
        key, i = varint(b, i)
        kind = key & 7
        if kind == 0:
            v, i = varint(b, i)
        elif kind == 1:
            v, i = b[i:i + 8], i + 8
        elif kind == 5:
            v, i = b[i:i + 4], i + 4
        elif kind == 2:
            n, i = varint(b, i)
            v, i = b[i:i + n], i + n
        else:
            raise ValueError(f"wire type {kind}")
        out.append((key >> 3, v))
    return out


def views(state: bytes) -> list[dict]:
    """The views of the viewer's state (field 5): name, class, origin, and
    the messages (level, text) the viewer shows on each."""
    found = []
    for number, v in fields(state):
        if number != 5:
            continue
        view = {"messages": []}
        for n, x in fields(v):
            if n in (2, 3, 4):
                view[{2: "class", 3: "name", 4: "origin"}[n]] = x.decode()
            elif n == 6:
                m = dict(fields(x))
                view["messages"].append((m.get(1, b"").decode(), m.get(2, b"").decode()))
        found.append(view)
    return found


def settle(page, timeout: float = 60) -> None:
    """Waits until the page draws the same picture twice in a row: the data
    has streamed in and the software rasterizer has drawn the last frame."""
    last, deadline = None, time.time() + timeout
    while time.time() < deadline:
        time.sleep(3)
        shot = page.screenshot()
        if shot == last:
            return
        last = shot


def render(rrd: pathlib.Path, png: pathlib.Path, expected: list[str]) -> tuple[list[dict], list[str]]:
    """Serves `rrd` with the blueprint, opens it in chromium, waits until
    every expected view is on the page, screenshots it; the views and any
    error the page logged."""
    from playwright.sync_api import sync_playwright

    web, grpc = free_port(), free_port()
    server = subprocess.Popen(
        open_in_rerun.viewer_command(rrd, web, grpc),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    errors: list[str] = []
    failed: list[str] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=BROWSER_FLAGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))
            url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy"
            for _ in range(30):
                try:
                    page.goto(url)
                    break
                except Exception:  # the server is still starting
                    time.sleep(0.5)
            shown: list[dict] = []
            deadline = time.time() + 90
            while time.time() < deadline:
                time.sleep(1)
                ready = page.evaluate("typeof window._handle !== 'undefined'")
                if ready:
                    state = bytes(page.evaluate("Array.from(window._handle.viewer_state())"))
                    shown = views(state)
                    if set(expected) <= {v.get("name") for v in shown}:
                        break
            settle(page)
            shown = views(bytes(page.evaluate("Array.from(window._handle.viewer_state())")))
            if page.evaluate("window._handle.has_panicked()"):
                errors.append("viewer panicked: " + str(page.evaluate("window._handle.panic_message()")))
            page.screenshot(path=str(png))
            browser.close()
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait()
    return shown, own_errors(errors, failed)


# What the page logs when a request fails, whatever the request.
NETWORK_ERRORS = ("Failed to load resource: net::", "TypeError: Failed to fetch")


def own_errors(errors: list[str], failed: list[str]) -> list[str]:
    """The page's errors, less those of requests to other hosts (this
    machine reaches no host outside, and the viewer asks one for news);
    a failed request to the local viewer server stays an error."""
    local = [u for u in failed if urllib.parse.urlparse(u).hostname in ("127.0.0.1", "localhost")]
    if local:
        return errors + [f"request failed: {u}" for u in local]
    hosts = sorted({urllib.parse.urlparse(u).hostname or u for u in failed})
    if hosts:
        print(f"ignored the failed requests to {', '.join(hosts)}", file=sys.stderr)
    return [e for e in errors if not e.startswith(NETWORK_ERRORS)]


def prediction_pixels(with_png: pathlib.Path, without_png: pathlib.Path, region) -> int:
    """Pixels of `region` that the predictions changed to a prediction colour."""
    a = Image.open(with_png).convert("RGB").crop(region)
    b = Image.open(without_png).convert("RGB").crop(region)
    near = lambda p: any(sum(abs(x - y) for x, y in zip(p, c)) < 60 for c in PREDICTION_COLOURS)
    return sum(1 for p, q in zip(a.get_flattened_data(), b.get_flattened_data()) if p != q and near(p))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=pathlib.Path)
    ap.add_argument("--screenshot", type=pathlib.Path, help="keep the page's screenshot here")
    args = ap.parse_args()
    if shutil.which("chromium") is None:
        print("chromium is not installed (tests/setup installs Debian's)", file=sys.stderr)
        return 1
    expected = make_rerun_blueprint.view_names()
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        shots = {}
        for predictions in (True, False):
            name = "with" if predictions else "without"
            cut(args.log, tmp / f"{name}.mcap", predictions)
            open_in_rerun.convert(tmp / f"{name}.mcap", tmp / f"{name}.rrd")
            shown, errors = render(tmp / f"{name}.rrd", tmp / f"{name}.png", expected)
            shots[name] = tmp / f"{name}.png"
            names = {v.get("name") for v in shown}
            failures += [f"{name}: view {n!r} is not on the page" for n in expected if n not in names]
            failures += [f"{name}: view {v.get('name')!r}: {lvl}: {msg}"
                         for v in shown for lvl, msg in v["messages"]]
            failures += [f"{name}: the page logged: {e}" for e in errors]
        camera = [v for v in shown if v.get("origin") == "/camera"]
        if not camera:
            failures.append("no view shows /camera")
        # The camera view is the left three fifths of the page, below the top bar.
        changed = prediction_pixels(shots["with"], shots["without"], (0, 40, 820, 880))
        if changed < 50:
            failures.append(f"only {changed} camera-view pixels show a prediction colour")
        if args.screenshot:
            shutil.copy(shots["with"], args.screenshot)
    for f in failures:
        print(f, file=sys.stderr)
    if not failures:
        print(f"{len(expected)} views, {changed} prediction pixels over the camera, no errors")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
