"""The trajectory dataset: one Parquet row per trajectory, with an explicit pyarrow schema.

Columns (``T`` = ``horizon``; lists are row-major / waypoint-major):

==================  =====================  ==================================================
column              type                   meaning
==================  =====================  ==================================================
scene_id            string                 unique per scene ("g<seed>-s<shard>-<index>")
planner             string                 "rrt" or "rrtstar"
seed                int64                  per-scene seed (numpy and OMPL streams derive it)
q_start             list<double>[6]        rad
goal_position       list<double>[3]        m
goal_rotation       list<double>[9]        row-major 3x3
goal_pose9          list<double>[9]        position + first two rotation columns
q_goal              list<double>[6]        rad, the max-manipulability valid IK solution
goal_manipulability double                 sqrt(det(J J^T)) at q_goal
capsules            list<list<double>[7]>  obstacles [p1, p2, radius] (m)
capsule_names       list<string>
trajectory          list<double>[T*6]      waypoint-major, rad
horizon             int32                  T
plan_time_s         double                 planner wall time (s)
path_length_rad     double                 joint-space length of the stored trajectory
raw_waypoints       int32                  waypoints of the planner's path
==================  =====================  ==================================================
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hatraj.core.io import atomic_path

__all__ = ["SCHEMA", "read_table", "rows_to_table", "trajectories", "write_table_atomic"]

SCHEMA = pa.schema(
    [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("planner", pa.string(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("q_start", pa.list_(pa.float64(), 6), nullable=False),
        pa.field("goal_position", pa.list_(pa.float64(), 3), nullable=False),
        pa.field("goal_rotation", pa.list_(pa.float64(), 9), nullable=False),
        pa.field("goal_pose9", pa.list_(pa.float64(), 9), nullable=False),
        pa.field("q_goal", pa.list_(pa.float64(), 6), nullable=False),
        pa.field("goal_manipulability", pa.float64(), nullable=False),
        pa.field("capsules", pa.list_(pa.list_(pa.float64(), 7)), nullable=False),
        pa.field("capsule_names", pa.list_(pa.string()), nullable=False),
        pa.field("trajectory", pa.list_(pa.float64()), nullable=False),
        pa.field("horizon", pa.int32(), nullable=False),
        pa.field("plan_time_s", pa.float64(), nullable=False),
        pa.field("path_length_rad", pa.float64(), nullable=False),
        pa.field("raw_waypoints", pa.int32(), nullable=False),
    ]
)


def rows_to_table(rows: list[dict[str, Any]], metadata: dict[str, Any] | None = None) -> pa.Table:
    """Rows (dicts keyed by column) -> a table with :data:`SCHEMA` (+ JSON metadata)."""
    cols = {f.name: [r[f.name] for r in rows] for f in SCHEMA}
    table = pa.Table.from_pydict(cols, schema=SCHEMA)
    if metadata is not None:
        table = table.replace_schema_metadata({"hatraj": json.dumps(metadata, sort_keys=True)})
    return table


def write_table_atomic(table: pa.Table, path: str | Path) -> None:
    """Write Parquet to ``path`` via a temp file and rename (no half-written files)."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def read_table(path: str | Path) -> pa.Table:
    """Read a dataset Parquet file and check its schema (column names and types)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: dataset file not found (run `dvc repro`)")
    table = pq.read_table(path)
    got = table.schema.remove_metadata()
    if not got.equals(SCHEMA):
        missing = [f.name for f in SCHEMA if f.name not in got.names]
        raise ValueError(
            f"{path}: schema does not match hatraj.data.dataset.SCHEMA"
            + (
                f" (missing columns: {', '.join(missing)})"
                if missing
                else " (column types differ)"
            )
        )
    return table


def trajectories(table: pa.Table) -> np.ndarray:
    """The ``trajectory`` column as ``[rows, T, 6]`` (rad)."""
    T = table.column("horizon").to_numpy()
    if len(T) and not np.all(T[0] == T):
        raise ValueError("rows have different horizons")
    flat = np.asarray(table.column("trajectory").combine_chunks().flatten(), dtype=float)
    return flat.reshape(len(table), int(T[0]) if len(T) else 0, 6)
