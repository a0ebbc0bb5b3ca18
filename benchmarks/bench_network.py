"""Benchmark: the consistency network's call on CPU, eager vs ``torch.compile`` vs ONNX Runtime.

One call of the student U-Net (``ConsistencyModel.student``: the network a consistency step
evaluates) on ``n`` candidates of one test scene (the normalized condition the sampler
builds), for ``n`` in ``--sizes``: the median wall time over ``--reps`` calls (the first two
dropped), and the largest absolute difference of each runtime's output from eager float32.
ONNX Runtime runs in its own process (its thread pool otherwise competes with torch's in
the same process), on the model exported by ``torch.onnx.export`` (opset 18). Writes
``reports/network.json`` / ``.md``. Needs the ``bench`` extra (``onnx``, ``onnxscript``,
``onnxruntime``)::

    python benchmarks/bench_network.py --sizes 16,150
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from harness import machine_specs
from hatraj.core.io import write_json_atomic, write_text_atomic

INPUTS = ("x", "k", "q_start", "goal9", "obstacles", "mask", "q_goal")


def network_inputs(planner, scene, n: int) -> tuple[torch.Tensor, ...]:
    """The student's inputs for ``n`` candidates of ``scene`` at the first sampling step, in
    :data:`INPUTS` order (normalized as :func:`hatraj.learning.ddpm.conditioned_eps` does)."""
    from hatraj.learning.condition import Condition

    cm = planner.consistency
    nz = cm.normalizer
    q_goal = planner.solve_goal(scene, 0)
    cond = Condition.from_scenes([scene], q_goal[None]).repeat(n)
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(n, cm.horizon, 6, generator=gen)
    k = torch.full((n,), int(cm.cfg.sample_timesteps[0]), dtype=torch.long)
    return (
        x,
        k,
        nz.joints(cond.q_start),
        nz.goal(cond.goal_pose9),
        nz.capsules(cond.capsules, cond.capsule_mask),
        cond.capsule_mask,
        nz.joints(cond.q_goal),
    )


def export_onnx(net: torch.nn.Module, inputs: Sequence[torch.Tensor], path: Path) -> Path:
    """``net`` (eval mode) exported to ONNX at ``path`` with a dynamic batch dimension."""
    batch = torch.export.Dim("batch", min=1, max=4096)
    shapes = {name: {0: batch} for name in INPUTS}
    torch.onnx.export(
        net.eval(),
        tuple(inputs),
        str(path),
        input_names=list(INPUTS),
        output_names=["eps"],
        dynamic_shapes=shapes,
        opset_version=18,
        dynamo=True,
    )
    return path


def onnx_run(
    path: Path, inputs: Sequence[torch.Tensor], reps: int = 1
) -> tuple[np.ndarray, float]:
    """ONNX Runtime's output for ``inputs`` and its median time (ms) over ``reps`` calls."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    names = {i.name for i in sess.get_inputs()}
    feed = {n: t.numpy() for n, t in zip(INPUTS, inputs) if n in names}
    ts = []
    out = None
    for _ in range(reps):
        t = time.perf_counter()
        out = sess.run(None, feed)[0]
        ts.append(1e3 * (time.perf_counter() - t))
    return out, float(np.median(ts[2:] if len(ts) > 2 else ts))


def _timed(fn, reps: int) -> tuple[torch.Tensor, float]:
    ts = []
    out = None
    for _ in range(reps):
        t = time.perf_counter()
        with torch.inference_mode():
            out = fn()
        ts.append(1e3 * (time.perf_counter() - t))
    return out, float(np.median(ts[2:] if len(ts) > 2 else ts))


def _ort_child(path: str, npz: str, reps: int) -> None:
    """In a child process: ONNX Runtime on the saved inputs; prints JSON, saves the output."""
    data = np.load(npz)
    inputs = [torch.from_numpy(data[n]) for n in INPUTS]
    out, ms = onnx_run(Path(path), inputs, reps)
    np.save(npz + ".out.npy", out)
    print(json.dumps({"ms": ms}))


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--sizes", default="16,150")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--out", default="reports/network")
    ap.add_argument("--ort-child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.ort_child:
        _ort_child(args.ort_child[0], args.ort_child[1], int(args.ort_child[2]))
        return {}
    from hatraj.evaluation.evaluate import load_test_scenes
    from hatraj.planner.planner import Planner

    planner = Planner.load(args.checkpoint, device="cpu", params=args.params)
    scene = load_test_scenes(Path(args.splits) / "test.parquet", 1)[0]
    net = planner.consistency.student.eval()
    compiled = torch.compile(net, dynamic=False)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = None
        for n in (int(v) for v in args.sizes.split(",")):
            inputs = network_inputs(planner, scene, n)
            eager, eager_ms = _timed(lambda inputs=inputs: net(*inputs), args.reps)
            t = time.perf_counter()
            with torch.inference_mode():
                compiled(*inputs)
            first_s = time.perf_counter() - t
            comp, comp_ms = _timed(lambda inputs=inputs: compiled(*inputs), args.reps)
            if onnx_path is None:
                onnx_path = export_onnx(net, inputs, Path(tmp) / "student.onnx")
            npz = str(Path(tmp) / f"in{n}.npz")
            np.savez(npz, **{k: v.numpy() for k, v in zip(INPUTS, inputs)})
            child = subprocess.run(
                [sys.executable, __file__, "--ort-child", str(onnx_path), npz, str(args.reps)],
                capture_output=True,
                text=True,
                check=True,
            )
            ort_ms = json.loads(child.stdout.strip().splitlines()[-1])["ms"]
            ort_out = np.load(npz + ".out.npy")
            rows.append(
                {
                    "candidates": n,
                    "eager_ms": eager_ms,
                    "compiled_ms": comp_ms,
                    "compile_first_call_s": first_s,
                    "onnxruntime_ms": ort_ms,
                    "compiled_max_abs_diff": float((comp - eager).abs().max()),
                    "onnxruntime_max_abs_diff": float(np.abs(ort_out - eager.numpy()).max()),
                }
            )
            print(rows[-1], flush=True)
    import onnxruntime

    report = {
        "command": "python benchmarks/bench_network.py" + (" " + " ".join(argv) if argv else ""),
        "machine": f"{machine_specs()}, CPU, torch "
        f"{torch.__version__}, {torch.get_num_threads()} threads, onnxruntime "
        f"{onnxruntime.__version__}",
        "rows": rows,
    }
    lines = [
        "# The consistency network on CPU: eager, torch.compile, ONNX Runtime",
        "",
        f"One student U-Net call (`benchmarks/bench_network.py`), median of {args.reps} calls "
        f"after two warm-ups. Machine: {report['machine']}. ONNX Runtime in its own process.",
        "",
        "| candidates | eager (ms) | torch.compile (ms) | first compiled call (s) | "
        "ONNX Runtime (ms) | max abs diff compiled / ONNX |",
        "|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['candidates']} | {r['eager_ms']:.1f} | {r['compiled_ms']:.1f} | "
            f"{r['compile_first_call_s']:.1f} | {r['onnxruntime_ms']:.1f} | "
            f"{r['compiled_max_abs_diff']:.1e} / {r['onnxruntime_max_abs_diff']:.1e} |"
        )
    lines += ["", f"Rerun: `{report['command']}`", ""]
    out = Path(args.out)
    write_json_atomic(report, out.with_suffix(".json"))
    write_text_atomic("\n".join(lines), out.with_suffix(".md"))
    return report


if __name__ == "__main__":
    main()
