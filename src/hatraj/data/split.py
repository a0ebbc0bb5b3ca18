"""Scene-disjoint train / val / test split of the generated shards (paper 42,000/5,000/500)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hatraj.core.config import SplitConfig
from hatraj.data.dataset import read_table

__all__ = ["SplitError", "split_dataset"]


class SplitError(ValueError):
    """The split asks for more trajectories than the dataset holds."""


def split_dataset(
    shard_files: list[Path], cfg: SplitConfig
) -> tuple[dict[str, pa.Table], dict[str, Any]]:
    """Tables ``{"train", "val", "test"}`` and a report. Scenes are shuffled with
    ``split.seed`` and assigned whole (all rows of a scene go to one split); the remainder
    beyond ``train + val + test`` is unused, as in the paper."""
    if not shard_files:
        raise SplitError("no generated shards found: run the generate stage first")
    table = pa.concat_tables([read_table(p) for p in sorted(shard_files)])
    table = table.sort_by("scene_id")
    scene_ids = np.asarray(table.column("scene_id").to_pylist())
    scenes = np.unique(scene_ids)
    need = cfg.train + cfg.val + cfg.test
    if need > len(table):
        raise SplitError(
            f"split asks for {need} trajectories (split.train={cfg.train} + split.val={cfg.val}"
            f" + split.test={cfg.test}) but the dataset has {len(table)}: lower the split "
            "counts or raise generate.n_scenes"
        )
    order = np.random.default_rng(cfg.seed).permutation(len(scenes))
    counts = np.bincount(np.searchsorted(scenes, scene_ids), minlength=len(scenes))
    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    targets = {"train": cfg.train, "val": cfg.val, "test": cfg.test}
    filled = dict.fromkeys(out, 0)
    names = iter(["test", "val", "train"])  # small splits first: exact counts
    current = next(names)
    for j in order:
        while current is not None and filled[current] >= targets[current]:
            current = next(names, None)
        if current is None:
            break
        if filled[current] + counts[j] > targets[current]:
            continue  # a scene is never split across sets
        out[current].append(str(scenes[j]))
        filled[current] += int(counts[j])
    tables = {}
    for name, ids in out.items():
        mask = pc.is_in(table.column("scene_id"), value_set=pa.array(sorted(ids), pa.string()))
        tables[name] = table.filter(mask)
        if len(tables[name]) != targets[name]:
            raise SplitError(
                f"could not fill split.{name}={targets[name]} with whole scenes "
                f"(got {len(tables[name])}); lower the split counts"
            )
    report = {
        "available": len(table),
        "scenes": len(scenes),
        "train": len(tables["train"]),
        "val": len(tables["val"]),
        "test": len(tables["test"]),
        "unused": len(table) - need,
    }
    for name, t in tables.items():
        p = t.column("planner").to_pylist()
        report[f"{name}_rrt_fraction"] = p.count("rrt") / len(p) if p else 0.0
    return tables, report
