"""Make the viewer screenshot README.md shows: the Sec. 5.2 case study in meshcat.

Solves ``configs/pick_place_inverse_time.yaml``, writes the viewer's
self-contained HTML (``chaosplan view DIR --html FILE``) with the arm placed at
t = t_f / 2 and the animation not started, and takes a screenshot of the page in
headless Chromium: ``docs/images/viewer_pick_place.png``.

Usage:
    python scripts/make_viewer_screenshot.py          # regenerate docs/images/viewer_pick_place.png
    python scripts/make_viewer_screenshot.py --check  # regenerate into a temporary folder; fail if the
                                                      # run or the screenshot fails, the new image is
                                                      # blank, or README does not show the committed one

Needs meshcat and Chromium (Debian's ``chromium``; ``--chromium PATH`` for another).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "pick_place_inverse_time.yaml"
IMAGE = ROOT / "docs" / "images" / "viewer_pick_place.png"
WINDOW = (800, 600)  # [px]
#: Headless Chromium without a GPU (software WebGL), a sandbox, a network or a profile of its own.
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
    "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def screenshot(chromium: str, page: Path, png: Path, profile: Path) -> Path:
    """Render ``page`` in headless Chromium and save a ``WINDOW``-sized PNG."""
    cmd = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png.resolve()}",
           f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=3000", page.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode != 0 or not png.is_file():
        raise RuntimeError(f"chromium failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return png


def is_blank(png: Path) -> bool:
    """Whether the image is (nearly) one colour."""
    import matplotlib.image

    return float(matplotlib.image.imread(png)[..., :3].std()) < 0.05


def make(dest: Path, chromium: str, fraction: float = 0.5) -> Path:
    """Solve the case study and write its viewer screenshot to ``dest``."""
    from chaosplan.run_writer import run_config
    from chaosplan.viewer import load_run_folder, write_html

    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / CONFIG.stem  # the page's caption names the folder
        run_config(CONFIG, run_dir, plots=False, html=False)
        run = load_run_folder(run_dir)
        page = write_html(run, Path(tmp) / "view.html", animate=False, t_display=fraction * run.plan.t_f)
        screenshot(chromium, page, Path(tmp) / "view.png", Path(tmp) / "profile")
        shutil.copyfile(Path(tmp) / "view.png", dest)
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium", help="Chromium binary")
    parser.add_argument("--time", type=float, default=0.5, help="the arm's time as a fraction of t_f (default 0.5)")
    args = parser.parse_args(argv)
    if not Path(args.chromium).is_file():
        print(f"chromium not found at {args.chromium} (apt-get install chromium, or --chromium PATH)", file=sys.stderr)
        return 1
    if not args.check:
        print(f"wrote {make(IMAGE, args.chromium, args.time).relative_to(ROOT)}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        fresh = make(Path(tmp) / IMAGE.name, args.chromium, args.time)
        if is_blank(fresh):
            print(f"the new screenshot is blank: {fresh}", file=sys.stderr)
            return 1
    shown = f"docs/images/{IMAGE.name}" in (ROOT / "README.md").read_text()
    if not shown or not IMAGE.is_file():
        print(f"README must show docs/images/{IMAGE.name}, and the image must be committed", file=sys.stderr)
        return 1
    print(f"ok: the viewer screenshot is made by this script, and README shows docs/images/{IMAGE.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
