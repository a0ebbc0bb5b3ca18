"""Write the README's results table from ``reports/metrics.json`` (the last full run), so
the README cannot drift from the run it reports; ``tests/test_readme.py`` checks it.

    python benchmarks/readme_results.py [--metrics reports/metrics.json] [--readme README.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hatraj.core.io import write_text_atomic
from hatraj.evaluation.report import README_BEGIN, README_END, readme_results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--metrics", default="reports/metrics.json")
    ap.add_argument("--readme", default="README.md")
    args = ap.parse_args()
    text = Path(args.readme).read_text()
    if README_BEGIN not in text or README_END not in text:
        raise SystemExit(f"{args.readme}: no results markers ({README_BEGIN} ... {README_END})")
    a = text.index(README_BEGIN)
    b = text.index(README_END) + len(README_END)
    table = readme_results(json.loads(Path(args.metrics).read_text()))
    write_text_atomic(text[:a] + table + text[b:], args.readme)
    print(f"{args.readme}: results table from {args.metrics}")


if __name__ == "__main__":
    main()
