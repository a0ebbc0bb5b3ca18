"""Data levers of the learned prior: train and distil a student on another training set.

A lever is a name, params overrides (``-S section.key=value``, YAML values, as ``dvc exp
run -S`` spells them) and optionally extra generated parts (``--part "k=v;k=v"``, each the
``generate`` stage's function with those overrides and its own seed, ``generate.seed + 100
+ k``). Its training set: every trajectory of ``data/generated`` outside the pipeline's
validation and test scenes (the pipeline's ``split.train`` keeps only the first 1,000),
plus the extra parts; its validation split: the pipeline's. The ``jerk`` teacher is trained
(``train:``) and distilled (``distill:``) as the pipeline does, into
``build/prior_levers/<name>/consistency-jerk.ckpt``; judge it with
``benchmarks/shifted_scenes.py --checkpoint ...`` on scenes it never saw. Run it alone::

    python benchmarks/prior_levers.py --name all_data
    python benchmarks/prior_levers.py --name broad -S train.max_steps=3300 \\
        -S distill.max_steps=1100 --part "scene.extra_obstacles=2;generate.n_scenes=2000" \\
        --part "scene.torso_azimuth_deg=[-80,80];scene.torso_distance=[0.5,0.95];\\
    scene.torso_bottom_height=[-0.3,0.1];scene.shoulder_flexion_deg=[-10,80];\\
    scene.shoulder_abduction_deg=[0,45];scene.elbow_flexion_deg=[20,120];\\
    generate.n_scenes=2000"

``--parts-only`` trains on the parts alone, e.g. paths planned with a larger clearance than
the one judged (``collision.clearance`` only while generating: the IK goals and the RRT paths
of the data keep 2.5 cm; the planner's verdicts keep ``params.yaml``'s 1 cm)::

    python benchmarks/prior_levers.py --name clear25 --parts-only --max-train 1000 \\
        --part "collision.clearance=0.025;generate.n_scenes=2600"

(the broad ranges reach part of the ``wide`` / ``seated`` families': azimuth to +-80 deg of
their +-100 deg, the pelvis to -0.3 m of their -0.25 to -0.45 m).
Results: ``reports/levers/data_levers.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import yaml

from hatraj.core.config import apply_overrides, check_params, load_params
from hatraj.core.io import write_json_atomic
from hatraj.data.generate import run_generate
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import train_diffusion, train_fingerprint


def override(params: dict[str, Any], items: list[str]) -> dict[str, Any]:
    """``params`` with each ``section.key=value`` set, checked."""
    p = apply_overrides(params, items)
    check_params(p)
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--name", required=True)
    ap.add_argument("-S", dest="set", action="append", default=[], help="section.key=value")
    ap.add_argument("--part", action="append", default=[], help='extra data: "k=v;k=v"')
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--data", default="data/generated")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument(
        "--parts-only", action="store_true", help="train on the extra parts alone (not the data)"
    )
    ap.add_argument(
        "--max-train", type=int, default=0, help="at most this many trajectories (0: all)"
    )
    args = ap.parse_args()
    base = load_params(args.params)
    p = override(base, args.set)
    root = Path("build/prior_levers") / args.name
    root.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    held = pa.concat_tables(
        [
            pq.read_table(Path(args.splits) / f"{s}.parquet", columns=["scene_id"])
            for s in ("val", "test")
        ]
    ).column("scene_id")
    tables = []
    for f in sorted(Path(args.data).glob("shard-*.parquet")) if not args.parts_only else []:
        t = pq.read_table(f)
        tables.append(t.filter(pc.invert(pc.is_in(t.column("scene_id"), value_set=held))))
    parts = []
    for k, spec in enumerate(args.part):
        q = override(p, [s.strip() for s in spec.split(";") if s.strip()])
        q["generate"]["seed"] = int(q["generate"]["seed"]) + 100 + k
        out = root / f"part-{k}"
        print(f"[{args.name}] generating part {k}: {spec}", flush=True)
        parts.append(run_generate(check_params(q), out))
        tables += [pq.read_table(f) for f in sorted(out.glob("shard-*.parquet"))]
    train = pa.concat_tables(
        [t.replace_schema_metadata(None) for t in tables], promote_options="default"
    )
    if args.max_train > 0:  # the same training-set size as the lever it is compared with
        train = train.slice(0, args.max_train)
    splits = root / "splits"
    splits.mkdir(exist_ok=True)
    pq.write_table(train, splits / "train.parquet")
    pq.write_table(pq.read_table(Path(args.splits) / "val.parquet"), splits / "val.parquet")
    (root / "params.yaml").write_text(yaml.safe_dump(p, sort_keys=False))
    print(f"[{args.name}] training on {train.num_rows} trajectories", flush=True)
    typed = check_params(p)
    teacher, student = root / "diffusion-jerk.ckpt", root / "consistency-jerk.ckpt"
    fp_file = root / "train" / "fingerprint.txt"
    if (
        teacher.is_file()
        and fp_file.is_file()
        and fp_file.read_text().strip() == train_fingerprint(typed, "jerk", splits)
    ):
        print(f"[{args.name}] teacher {teacher} is this lever's: kept", flush=True)
    else:
        train_diffusion(typed, "jerk", splits, teacher, root / "train")
    distill_consistency(typed, "jerk", teacher, splits, student, root / "distill")
    record = {
        "name": args.name,
        "overrides": args.set,
        "parts": args.part,
        "parts_only": args.parts_only,
        "max_train": args.max_train,
        "part_reports": parts,
        "train_rows": train.num_rows,
        "wall_s": time.perf_counter() - t0,
        "checkpoint": str(student),
    }
    write_json_atomic(record, root / "lever.json")
    print(json.dumps(record, indent=1, default=str))


if __name__ == "__main__":
    main()
