"""The consistency network compiled (``torch.compile``) and exported (ONNX Runtime) gives the
eager network's output to float32 tolerance (``benchmarks/bench_network.py`` times them)."""

import numpy as np
import pytest
import torch

from hatraj.planner.planner import Planner
from tests.conftest import load_benchmark
from tests.planner.test_planner import _scene


def _bench():
    return load_benchmark("bench_network")


@pytest.fixture(scope="module")
def student_and_inputs(ckpts, collision):
    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    inputs = _bench().network_inputs(planner, _scene(collision), 5)
    return planner.consistency.student.eval(), inputs


@pytest.mark.slow
def test_compiled_network_equals_eager(student_and_inputs):
    net, inputs = student_and_inputs
    with torch.inference_mode():
        eager = net(*inputs)
        compiled = torch.compile(net, dynamic=False)(*inputs)
    assert compiled.shape == eager.shape
    torch.testing.assert_close(compiled, eager, rtol=1e-4, atol=1e-5)


def test_onnx_export_equals_eager(student_and_inputs, tmp_path):
    pytest.importorskip("onnxruntime", reason="the bench extra: pip install -e .[bench]")
    pytest.importorskip("onnxscript", reason="the bench extra: pip install -e .[bench]")
    bench = _bench()
    net, inputs = student_and_inputs
    with torch.inference_mode():
        eager = net(*inputs).numpy()
    path = bench.export_onnx(net, inputs, tmp_path / "student.onnx")
    out, _ = bench.onnx_run(path, inputs)
    np.testing.assert_allclose(out, eager, rtol=1e-4, atol=1e-5)
    # the batch dimension is dynamic: another candidate count runs on the same file
    more = tuple(t.repeat_interleave(2, 0) if t.ndim else t for t in inputs)
    out2, _ = bench.onnx_run(path, more)
    with torch.inference_mode():
        np.testing.assert_allclose(out2, net(*more).numpy(), rtol=1e-4, atol=1e-5)
