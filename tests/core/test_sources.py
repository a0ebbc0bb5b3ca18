"""Params sources: packaged defaults, a partial file over a base, overrides."""

from __future__ import annotations

import pytest

from hatraj.core.config import ConfigError, check_params, load_params
from hatraj.core.sources import default_params, merge_params, resolve_params
from tests.conftest import ROOT


def test_the_packaged_defaults_are_the_projects_params():
    assert default_params() == load_params(ROOT / "params.yaml")
    assert resolve_params(None) == check_params(load_params(ROOT / "params.yaml"))


def test_an_overlay_sets_only_the_keys_it_names(params):
    out = merge_params(params, {"planner": {"deadline_ms": 123.0}, "scene": None})
    assert out["planner"]["deadline_ms"] == 123.0
    assert {k: v for k, v in out.items() if k != "planner"} == {
        k: v for k, v in params.items() if k != "planner"
    }
    assert params["planner"]["deadline_ms"] != 123.0  # the base is not changed
    with pytest.raises(ConfigError, match=r"planner\.deadline"):
        merge_params(params, {"planner": {"deadline": 1}})
    with pytest.raises(ConfigError, match="unknown section 'plannerr'"):
        merge_params(params, {"plannerr": {}})


def test_overrides_go_last_and_typed_params_are_kept(params, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("planner:\n  deadline_ms: 50\n")
    p = resolve_params(params, f, ["planner.deadline_ms=70"])
    assert p.planner.deadline_ms == 70.0
    typed = check_params(params)
    assert resolve_params(None, typed) is typed
    assert resolve_params(None, typed, ["planner.threads=1"]).planner.threads == 1
    with pytest.raises(ConfigError, match=r"planner\.threads"):
        resolve_params(params, None, ["planner.threads=many"])


def test_a_section_or_key_added_after_a_checkpoint_comes_from_the_defaults(params):
    import copy

    old = copy.deepcopy(params)
    del old["monitor"]  # a section hatraj gained later
    del old["planner"]["line_first"]  # a key it gained later
    old["planner"]["deadline_ms"] = 77.0  # the stored value is kept
    p = resolve_params(old)
    d = default_params()
    assert p.planner.line_first == d["planner"]["line_first"]
    assert p.planner.deadline_ms == 77.0
    assert p.monitor.plan_margin == d["monitor"]["plan_margin"]


def test_a_key_removed_since_a_checkpoint_was_stored_is_dropped(params):
    """A checkpoint's stored params with a key hatraj no longer has (registered in
    ``hatraj.learning.ddpm._REMOVED_KEYS``) load; an unregistered unknown key is refused."""
    import copy

    from hatraj.learning.ddpm import stored_params

    old = copy.deepcopy(params)
    old["planner"]["escape_first_batch"] = False  # tried and removed on 2026-12-22
    old["collision"]["exact_band"] = 0.005  # removed on 2026-12-17
    p = resolve_params(stored_params({"params": old}))
    assert p.planner.deadline_ms == params["planner"]["deadline_ms"]
    old["planner"]["no_such_key"] = 1
    with pytest.raises(ConfigError, match=r"planner\.no_such_key"):
        resolve_params(stored_params({"params": old}))
