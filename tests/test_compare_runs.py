"""``benchmarks/compare_runs.py``: both report schemas, and the pooled rows."""

from tests.conftest import load_benchmark


def test_family_summaries_of_both_schemas_and_the_pooled_rows():
    c = load_benchmark("compare_runs")
    new = {
        "learned_alone": {
            "success_strict": 97.0,
            "success_strict_hard": 90.0,
            "fallback": 0.0,
            "time_ms_median": 20.0,
            "time_ms_p95": 90.0,
        }
    }
    assert c._call(new, "learned alone") == {
        "strict": 97.0,
        "strict_hard": 90.0,
        "fallback": 0.0,
        "ms_median": 20.0,
        "ms_p95": 90.0,
    }
    old = {"calls": {"default": {"strict": 99.0}}}
    assert c._call(old, "default") == {"strict": 99.0}
    row = lambda ok, fb, ms: {"valid": ok, "fallback": fb, "ms": ms}  # noqa: E731
    run = {"per_scene": {
        "a": [{n: row(True, n == "RRTConnect alone", 10.0) for n in
               ("learned alone", "RRTConnect alone", "default")}],
        "b": [{"learned alone": row(False, False, 500.0),
               "RRTConnect alone": row(True, True, 30.0), "default": row(True, True, 40.0)}],
    }}  # fmt: skip
    p = c.pooled(run)
    assert p["learned alone"] == {"scenes": 2, "strict": 50.0, "fallback": 0.0,
                                  "ms_median": 255.0, "ms_p95": 475.5}  # fmt: skip
    assert p["default"]["strict"] == 100.0 and p["default"]["fallback"] == 50.0
    assert c.pooled({"families": {}}) == {}
