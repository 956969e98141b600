"""Make the images README.md shows: the Sec. 5.2 case study's plots.

Runs ``configs/pick_place_inverse_time.yaml`` and its deterministic twin and copies
the plots listed in ``IMAGES`` into ``docs/images/`` as ``<config name>_<plot>.png``.

Usage:
    python scripts/make_readme_images.py          # regenerate docs/images/
    python scripts/make_readme_images.py --check  # regenerate into a temporary folder;
                                                  # fail if a README image is missing or
                                                  # a run fails
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: (config, plot) pairs README.md shows.
IMAGES = [
    ("pick_place_inverse_time", "torques"),
    ("pick_place_inverse_time", "snapshots"),
    ("pick_place_inverse_time_deterministic", "torques"),
]


def make(dest: Path) -> list[Path]:
    from chaosplan.runner import run_config

    dest.mkdir(parents=True, exist_ok=True)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in dict.fromkeys(c for c, _ in IMAGES):
            run_dir = Path(tmp) / name
            run_config(ROOT / "configs" / f"{name}.yaml", run_dir)
            for plot in (p for c, p in IMAGES if c == name):
                target = dest / f"{name}_{plot}.png"
                shutil.copyfile(run_dir / f"{plot}.png", target)
                out.append(target)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    if not args.check:
        for p in make(ROOT / "docs" / "images"):
            print(f"wrote {p.relative_to(ROOT)}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        made = {p.name for p in make(Path(tmp))}
    shown = set(re.findall(r"docs/images/([\w.-]+\.png)", (ROOT / "README.md").read_text()))
    missing = [n for n in sorted(shown) if n not in made or not (ROOT / "docs" / "images" / n).is_file()]
    if missing:
        print(f"README images not made or not committed: {', '.join(missing)}", file=sys.stderr)
        return 1
    print(f"ok: {len(shown)} README images are made by this script and committed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
