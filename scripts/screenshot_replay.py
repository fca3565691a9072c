"""Take a PNG screenshot of a Meshcat replay (``recording.html``) with headless Chromium.

Example:
    python scripts/screenshot_replay.py out/simulate/recording.html docs/meshcat.png
"""

import argparse
import sys
import tempfile
from pathlib import Path

from scenex_drake.browser import CHROMIUM, screenshot


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("html", help="a self-contained Meshcat replay (scenex simulate writes recording.html)")
    parser.add_argument("png", help="output PNG file")
    parser.add_argument("--size", default="1280x720", help="window size WIDTHxHEIGHT in pixels")
    parser.add_argument("--wait-ms", type=int, default=6000,
                        help="virtual time Chromium lets the page run before the shot (ms); the replay "
                             "starts at once, so larger values show a later moment")
    args = parser.parse_args(argv)
    html = Path(args.html)
    if not html.is_file():
        print(f"screenshot_replay: error: {html} does not exist", file=sys.stderr)
        return 2
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"screenshot_replay: error: --size must be WIDTHxHEIGHT, got {args.size!r}", file=sys.stderr)
        return 2
    if CHROMIUM is None:
        print("screenshot_replay: error: chromium not found (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        code, err = screenshot(html, args.png, Path(tmp) / "chromium", size=(w, h), budget_ms=args.wait_ms)
    if not Path(args.png).is_file():
        print(f"screenshot_replay: error: chromium exited {code} without a screenshot: {err[-300:]}",
              file=sys.stderr)
        return 1
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
