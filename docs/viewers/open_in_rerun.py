"""Opens a review log in Rerun with the project's blueprint, in one step:

    .venv/bin/python docs/viewers/open_in_rerun.py reports/default/review/zara01.mcap
    .venv/bin/python docs/viewers/open_in_rerun.py LOG --web   # the web viewer

It converts the log to an .rrd under the blueprint's application id (Rerun
would name the recording after the file, and a blueprint applies only to its
own application id), then starts the viewer on the .rrd and
docs/viewers/rdb-review.rbl.
"""
import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile

HERE = pathlib.Path(__file__).resolve().parent
BLUEPRINT = HERE / "rdb-review.rbl"
APPLICATION_ID = "rdb-review"


def rerun_cli() -> str:
    """The `rerun` beside this Python (the venv's), else the one on PATH."""
    beside = pathlib.Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        sys.exit("rerun is not installed: pip install rerun-sdk")
    return found


def convert(log: pathlib.Path, rrd: pathlib.Path) -> None:
    """The review log as an .rrd recording of APPLICATION_ID."""
    done = subprocess.run(
        [rerun_cli(), "mcap", "convert", str(log), "--application-id", APPLICATION_ID,
         "-o", str(rrd)],
        capture_output=True, text=True,
    )
    if done.returncode != 0:
        sys.exit(f"{log}: rerun could not convert it: {done.stderr.strip()}")


def viewer_command(rrd: pathlib.Path, web_port: int | None, grpc_port: int) -> list[str]:
    """The `rerun` command that shows `rrd` with the blueprint (web viewer if `web_port`)."""
    cmd = [rerun_cli()]
    if web_port is not None:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    return cmd + [str(rrd), str(BLUEPRINT)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=pathlib.Path, help="a review log (reports/<run>/review/*.mcap)")
    ap.add_argument("--web", action="store_true", help="serve the web viewer instead of a window")
    ap.add_argument("--web-port", type=int, default=9090)
    ap.add_argument("--port", type=int, default=9876, help="the viewer's gRPC port")
    args = ap.parse_args()
    if not args.log.is_file():
        sys.exit(f"{args.log}: no such review log")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = pathlib.Path(tmp) / (args.log.stem + ".rrd")
        convert(args.log, rrd)
        if args.web:
            url = f"http://127.0.0.1:{args.web_port}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{args.port}%2Fproxy"
            print(f"open {url}", flush=True)
        subprocess.run(viewer_command(rrd, args.web_port if args.web else None, args.port))


if __name__ == "__main__":
    main()
