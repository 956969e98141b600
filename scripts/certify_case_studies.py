"""Certify the case studies of issue 13 and print the table of docs/case_studies.md ("Certified plans").

``chaosplan certify`` on the uncertain Sec. 5.1 (``pick_place_forward_effort.yaml``), Sec. 5.2
(``pick_place_inverse_time.yaml``), the narrow Sec. 5.3 (``double_pendulum_hybrid_power_narrow.yaml``)
and the declared-spread Sec. 5.3 (``double_pendulum_hybrid_power.yaml``), each into ``OUT/<config>/``,
then one Markdown row per config from its ``certificate.json``: status, rounds, objective before -> after,
t_f, draws, seed, fine grid and the claims that are not certified. A config already certified in
``OUT`` (its ``certificate.json`` present) is not run again unless ``--force``.

    python scripts/certify_case_studies.py --out out/certify --samples 2000 --workers 2   # ~1 h on 2 cores
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIGS = [
    ("Sec. 5.1", "pick_place_forward_effort.yaml"),
    ("Sec. 5.2", "pick_place_inverse_time.yaml"),
    ("Sec. 5.3 narrow", "double_pendulum_hybrid_power_narrow.yaml"),
    ("Sec. 5.3 declared", "double_pendulum_hybrid_power.yaml"),
]


def row(label: str, cert: dict) -> str:
    o, t = cert["objective"], cert["t_f"]
    bad = [f"{c['name']} ({c['verdict']})" for c in cert["claims"] if c["verdict"] != "pass"]
    return (f"| {label} | {cert['status']} | {len(cert['rounds'])} | {o['name']} {o['before']:.4g} -> {o['after']:.4g} "
            f"({100 * (o['relative_change'] or 0):+.1f} %) | {t['before']:.4f} -> {t['after']:.4f} s | {cert['n_samples']} "
            f"(seed {cert['seed_of_certificate']}) | {cert['grid']['n_grid']} ({cert['grid']['n_nodes']} nodes) | "
            f"{'; '.join(bad) or 'every claim passes'} |")


def main() -> int:
    from chaosplan.certify import certify
    from chaosplan.distributed import open_engine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/certify"))
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--max-rounds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--only", nargs="*", help="config file names to run (default: all four)")
    ap.add_argument("--force", action="store_true", help="run configs whose certificate.json exists again")
    args = ap.parse_args()
    rows = []
    with open_engine(args.workers, None) as engine:
        for label, name in CONFIGS:
            if args.only and name not in args.only:
                continue
            out = args.out / Path(name).stem
            if args.force or not (out / "certificate.json").is_file():
                certify(REPO / "configs" / name, out, args.samples, max_rounds=args.max_rounds, engine=engine, progress=sys.stderr)
            rows.append(row(label, json.loads((out / "certificate.json").read_text())))
    print("| case | status | rounds | objective | t_f | draws | fine grid | claims not certified |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
