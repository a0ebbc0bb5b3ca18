"""DVC stage `split`: data/generated -> data/splits/{train,val,test}.parquet."""

from __future__ import annotations

import argparse
from pathlib import Path

from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic
from hatraj.data.dataset import write_table_atomic
from hatraj.data.split import split_dataset
from hatraj.tracking.runs import log_metrics, stage_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--data", default="data/generated")
    ap.add_argument("--out", default="data/splits")
    ap.add_argument("--report", default="reports/split.json")
    args = ap.parse_args()
    # every section typed and checked, so a bad value anywhere stops us before any work
    params = check_params(load_params(args.params))
    cfg = params.split
    tables, report = split_dataset(sorted(Path(args.data).glob("shard-*.parquet")), cfg)
    for name, table in tables.items():
        write_table_atomic(table.replace_schema_metadata(None), Path(args.out) / f"{name}.parquet")
    write_json_atomic(report, args.report)
    with stage_run("split", params.sections(("split",))):
        log_metrics(report)
    print(f"split: train {report['train']}, val {report['val']}, test {report['test']}")


if __name__ == "__main__":
    main()
