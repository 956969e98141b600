"""Make the images README.md shows: the Sec. 5.1 and 5.2 case studies' plots and the real-arm workcells'.

Runs the configs named in ``IMAGES`` (``configs/<name>.yaml``: the inverse
time-optimal pick-and-place and its deterministic twin, the forward effort-optimal
one and its deterministic twin) and copies the plots listed there into
``docs/images/`` as ``<config name>_<plot>.png``; runs the Pareto sweeps in
``SWEEPS`` (``chaosplan.sweep``) and copies their fronts as ``<config name>_pareto.png``.

Usage:
    python scripts/make_readme_images.py          # regenerate docs/images/
    python scripts/make_readme_images.py --only panda_shelf_closed_loop   # one config's images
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
    # Sec. 5.1, Fig. 2-4: the uncertain effort-optimal plan and the deterministic one, both over the family.
    ("pick_place_forward_effort", "tip_path"),
    ("pick_place_forward_effort_deterministic", "tip_path"),
    # The real-arm workcells: the UR5's torques over its payload family, the Panda reaching into the shelf.
    ("ur5_pick_place", "torques"),
    ("panda_shelf", "snapshots"),
    # The Panda's closed-loop twin: the applied torque (feedback included) over the family.
    ("panda_shelf_closed_loop", "torques"),
]
#: README images another script makes (and checks with its own --check): name -> script.
MADE_ELSEWHERE = {
    "viewer_pick_place.png": "scripts/make_viewer_screenshot.py",
}
#: (config, weights) of the Pareto sweeps README.md shows (effort + w * terminal variance).
SWEEPS = [
    ("pick_place_forward_variance", [0.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 1.0e4]),
]


def make(dest: Path, only: str | None = None) -> list[Path]:
    from chaosplan.run_writer import run_config

    dest.mkdir(parents=True, exist_ok=True)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in dict.fromkeys(c for c, _ in IMAGES if only in (None, c)):
            run_dir = Path(tmp) / name
            run_config(ROOT / "configs" / f"{name}.yaml", run_dir)
            for plot in (p for c, p in IMAGES if c == name):
                target = dest / f"{name}_{plot}.png"
                shutil.copyfile(run_dir / f"{plot}.png", target)
                out.append(target)
        for name, weights in (s for s in SWEEPS if only in (None, s[0])):
            out.append(_sweep(name, weights, Path(tmp) / f"{name}_sweep", dest))
    return out


def _sweep(name: str, weights: list[float], run_dir: Path, dest: Path) -> Path:
    """Run one Pareto sweep and copy its front; fail if a weight failed."""
    from chaosplan.config import load_config
    from chaosplan.scenario import build_scenario
    from chaosplan.sweep import run_sweep

    cfg, base = load_config(ROOT / "configs" / f"{name}.yaml")
    print(f"sweep {name}: effort + w * terminal_variance", file=sys.stderr)
    res = run_sweep(build_scenario(cfg, base), weights, run_dir, runs=False, progress=sys.stderr)
    if res.failed:
        raise SystemExit(f"sweep {name}: weights failed: {', '.join(f'{p.weight:g} ({p.status})' for p in res.failed)}")
    target = dest / f"{name}_pareto.png"
    shutil.copyfile(run_dir / "pareto.png", target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true")
    names = sorted({c for c, _ in IMAGES} | {c for c, _ in SWEEPS})
    parser.add_argument("--only", metavar="CONFIG", choices=names, help="regenerate the images of this config only")
    args = parser.parse_args(argv)
    if args.check and args.only:
        parser.error("--check regenerates every image; it takes no --only")
    if not args.check:
        for p in make(ROOT / "docs" / "images", args.only):
            print(f"wrote {p.relative_to(ROOT)}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        made = {p.name for p in make(Path(tmp))}
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    shown = {n for page in pages for n in re.findall(r"images/([\w.-]+\.png)", page.read_text())}
    made_here = shown - set(MADE_ELSEWHERE)
    missing = [n for n in sorted(shown) if (n in made_here and n not in made) or not (ROOT / "docs" / "images" / n).is_file()]
    if missing:
        print(f"README images not made or not committed: {', '.join(missing)}", file=sys.stderr)
        return 1
    print(f"ok: {len(made_here)} README images are made by this script, {len(shown) - len(made_here)} by "
          f"{', '.join(sorted(set(MADE_ELSEWHERE.values())))}; all committed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
