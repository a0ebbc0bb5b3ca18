"""Ablation of the learned planner's inference: the same checkpoints, test scenes and seed,
one params change per row, each row produced by the user's ``Planner`` (through
:func:`hatraj.evaluation.evaluate.run_learned`, as the evaluate stage does).

Writes ``reports/ablation.md`` (table + the params of each row + the command that reruns it)
and ``reports/ablation.json``. Rows given on the command line as ``name=override,...``
(``section.key=value``, YAML values; ``checkpoint=PATH`` picks the row's checkpoint,
default ``--checkpoint``), e.g.::

    python benchmarks/ablation.py --scenes 20 \\
        --row "default=" --row "no smoothing=smoothing.modes=0" \\
        --row "paper sampling=smoothing.modes=0,refine.enabled=false"

Without ``--row`` the standard rows below are run. Run it alone: timings share the cores.
"""

from __future__ import annotations

import argparse
import copy
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import torch
import yaml

from harness import machine_specs
from hatraj.core.config import load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.evaluation.evaluate import load_test_scenes, run_learned, summarize
from hatraj.planner.planner import Planner
from hatraj.tracking.runs import log_metrics, stage_run

PAPER_CKPT = "build/paper-faithful/models/consistency-jerk.ckpt"  # train_paper_faithful.sh
PAPER_STEPS = "steps=199 132 66 0"  # Algorithm 2 with the paper's M = 4
PAPER_GUIDANCE = "consistency_guidance.scale=0.5,consistency_guidance.last_steps=-1"
PAPER_INFERENCE = f"{PAPER_STEPS},{PAPER_GUIDANCE},smoothing.modes=0,refine.enabled=false"
STANDARD_ROWS = (
    "default=",
    "no smoothing=smoothing.modes=0",
    "smoothing 8 modes=smoothing.modes=8",
    "smoothing in sampler=smoothing.in_sampler=true",
    "guided (eta 0.5)=consistency_guidance.scale=0.5",
    f"4 steps (paper M)={PAPER_STEPS}",
    f"4 steps, guided at every step (paper)={PAPER_STEPS},{PAPER_GUIDANCE}",
    "no refinement=refine.enabled=false",
    f"paper inference (4 guided steps, no smoothing, no refinement)={PAPER_INFERENCE}",
    "nojerk model=checkpoint=models/consistency-nojerk.ckpt",
    "nojerk model, no smoothing=checkpoint=models/consistency-nojerk.ckpt,smoothing.modes=0",
    f"paper-faithful model + paper inference=checkpoint={PAPER_CKPT},{PAPER_INFERENCE}",
    f"paper-faithful model + default inference=checkpoint={PAPER_CKPT},steps=199",
)
COLUMNS = (
    ("success_paper", "paper %", "{:.0f}"),
    ("success_strict", "strict %", "{:.0f}"),
    ("success_strict_unrefined", "strict before refine %", "{:.0f}"),
    ("success_strict_at_1", "strict@1 %", "{:.0f}"),
    ("joint_jerk_strict", "joint jerk (rad²/s⁶)", "{:.3g}"),
    ("joint_jerk_median_strict", "joint jerk median", "{:.3g}"),
    ("ee_jerk_strict", "EE jerk (m²/s⁶)", "{:.3g}"),
    ("ee_jerk_median_strict", "EE jerk median", "{:.3g}"),
    ("ee_path_strict", "EE path (m)", "{:.3f}"),
    ("manipulability_strict", "manip.", "{:.4f}"),
    ("min_clearance_strict", "min clearance (m)", "{:.3f}"),
    ("time_ms_median", "median ms", "{:.0f}"),
)


def parse_row(text: str) -> tuple[str, str | None, dict[str, Any]]:
    """``"name=checkpoint=PATH,steps=M,sec.key=val,..."`` -> (name, PATH or None,
    {"sec.key": val}); ``steps=M`` or ``steps=199 99 0`` (the consistency steps of the
    call, M evenly spaced ones or the timesteps) is returned in the overrides as
    ``"steps"``."""
    name, _, rest = text.partition("=")
    if not name:
        raise SystemExit(f"--row {text!r}: expected name=section.key=value,...")
    over: dict[str, Any] = {}
    ckpt = None
    for item in filter(None, rest.split(",")):
        key, sep, val = item.partition("=")
        if sep and key == "checkpoint":
            ckpt = val
            continue
        if sep and key == "steps":  # M, or the timesteps separated by spaces
            ks = [int(v) for v in val.split()]
            over["steps"] = ks[0] if len(ks) == 1 else ks
            continue
        if not sep or "." not in key:
            raise SystemExit(f"--row {text!r}: override {item!r} must be section.key=value")
        over[key] = yaml.safe_load(val)
    return name, ckpt, over


def apply_overrides(params: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(params)
    for key, val in over.items():
        if key == "steps":  # a call argument, not a params key
            continue
        sec, k = key.split(".", 1)
        if sec not in out or k not in out[sec]:
            raise SystemExit(f"override {key}: no such key in params.yaml")
        out[sec][k] = val
    return out


def log_rows(results: list[dict[str, Any]], command: str) -> None:
    """One MLflow run per row (``ablation: <row>``: its checkpoint, overrides, the command
    and its summary metrics), comparable in the UI."""
    for r in results:
        params = {"checkpoint": r["checkpoint"], "command": command[:500], **r["overrides"]}
        with stage_run(f"ablation: {r['row']}", params):
            log_metrics({k: v for k, v in r["summary"].items() if v is not None})


def add_row_arguments(ap: argparse.ArgumentParser, out: str) -> None:
    """The options every row-based benchmark shares: sampler, scenes, rows, output stem."""
    ap.add_argument("--sampler", default="consistency", choices=("consistency", "diffusion"))
    ap.add_argument("--scenes", type=int, default=20, help="first N test scenes")
    ap.add_argument("--test", default="data/splits/test.parquet")
    ap.add_argument("--row", action="append", help="name=section.key=value,... (repeatable)")
    ap.add_argument("--out", default=out)


def planned_rows(args: argparse.Namespace, standard: tuple[str, ...]):
    """``(params, test scenes, [(row text, name, checkpoint or None, overrides, row params)])``
    for the ``--row`` options (``standard`` without any), torch seeded."""
    torch.manual_seed(0)
    base = load_params()
    scenes = load_test_scenes(args.test, args.scenes)
    rows = []
    for text in args.row or standard:
        name, ckpt, over = parse_row(text)
        rows.append((text, name, ckpt, over, apply_overrides(base, over)))
    return base, scenes, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    add_row_arguments(ap, "reports/ablation")
    ap.add_argument(
        "--log-json", default=None, help="only log the rows of this ablation JSON to MLflow"
    )
    args = ap.parse_args()
    if args.log_json:
        done = json.loads(Path(args.log_json).read_text())
        log_rows(done["rows"], done["command"])
        print(f"logged {len(done['rows'])} rows of {args.log_json} to MLflow")
        return
    base, scenes, planned = planned_rows(args, STANDARD_ROWS)
    results = []
    for _, name, ckpt, over, params in planned:
        ckpt = ckpt or args.checkpoint
        planner = Planner.load(ckpt, device="cpu", params=params)
        t0 = time.perf_counter()

        def progress(n: str, i: int, total: int, t0: float = t0) -> None:
            if i % 5 == 0 or i == total:
                el = time.perf_counter() - t0
                print(
                    f"[{n}] {i}/{total} scenes, {el:.0f} s, ETA {el / i * (total - i):.0f} s",
                    flush=True,
                )

        rows = run_learned(
            name,
            planner,
            args.sampler,
            scenes,
            warmup=1,
            progress=progress,
            steps=over.get("steps"),
        )
        summary = summarize(rows)
        results.append({"row": name, "checkpoint": ckpt, "overrides": over, "summary": summary})
        print(name, {k: summary.get(k) for k, _, _ in COLUMNS}, flush=True)
    machine = f"{machine_specs()}, torch {torch.__version__}, CPU"
    cmd = " ".join(shlex.quote(a) for a in [sys.executable.split("/")[-1], *sys.argv])
    lines = [
        "# Inference ablation of the learned planner",
        "",
        f"Sampler `{args.sampler}`, the first {len(scenes)} test "
        f"scenes of `{args.test}`, seed `evaluate.seed` = {base['evaluate']['seed']}, "
        f"{base['evaluate']['n_candidates']} candidates; machine: {machine}. Quality columns"
        " are means over strictly successful scenes (the selected trajectory). The"
        f" paper-faithful checkpoint `{PAPER_CKPT}` is made by"
        " `benchmarks/train_paper_faithful.sh` (same data and trainer, pose condition only,"
        " absolute parameterization, no goal inpainting, the paper's raw jerk term with"
        " lambda 1e-9, M = 4 guided steps by default). Jerk medians: over the successful"
        " scenes, robust to the few rough ones that dominate the means.",
        "",
        "Rerun: `" + cmd + "`",
        "",
        "| row | checkpoint | params overrides | " + " | ".join(c[1] for c in COLUMNS) + " |",
        "|---|---|---|" + "---|" * len(COLUMNS),
    ]
    for r in results:
        over = ", ".join(f"`{k}={v}`" for k, v in r["overrides"].items()) or "(params.yaml)"
        cells = []
        for key, _, fmt in COLUMNS:
            v = r["summary"].get(key)
            cells.append("–" if v is None else fmt.format(v))
        lines.append(f"| {r['row']} | `{r['checkpoint']}` | {over} | " + " | ".join(cells) + " |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic("\n".join(lines) + "\n", out.with_suffix(".md"))
    write_json_atomic(
        {"command": cmd, "machine": machine, "rows": results}, out.with_suffix(".json")
    )
    log_rows(results, cmd)
    print(f"wrote {out.with_suffix('.md')}; one MLflow run per row")


if __name__ == "__main__":
    main()
