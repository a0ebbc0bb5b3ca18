"""The README and docs say what the project does: the results table is the committed run's
``reports/metrics.json``, and every command they show exists with the options it uses."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys

import pytest
import yaml

from hatraj.evaluation.report import README_BEGIN, README_END, readme_results
from tests.conftest import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _commands() -> list[tuple[str, str]]:
    """``(file, command line)`` of every line in a ```bash block (continuations joined,
    comments dropped)."""
    out = []
    for f in DOCS:
        for block in re.findall(r"```bash\n(.*?)```", f.read_text(), flags=re.S):
            text = re.sub(r"\\\n\s*", " ", block)
            for line in text.splitlines():
                line = line.split("  #")[0].strip()
                if line and not line.startswith("#"):
                    out.append((f.name, line))
    return out


def test_readme_results_equal_the_committed_metrics():
    text = (ROOT / "README.md").read_text()
    a, b = text.index(README_BEGIN), text.index(README_END) + len(README_END)
    metrics = json.loads((ROOT / "reports/metrics.json").read_text())
    assert text[a:b] == readme_results(metrics), "run python benchmarks/readme_results.py"
    assert len(text.splitlines()) <= 250


def test_readme_speaks_of_the_project_only():
    for f in [*DOCS, *(ROOT / "benchmarks").glob("*.md")]:
        # words about how the work was done, not about the project (spelled in pieces so
        # that this file does not say them either)
        for word in ("ses" + "sion", "was " + "lent", "not " + "drawn", "the device " + "tool"):
            assert word not in f.read_text().lower(), (f.name, word)


def _help(argv: list[str]) -> str:
    from hatraj.cli import main

    with pytest.raises(SystemExit) as e:
        main([*argv, "--help"])
    assert e.value.code == 0
    return ""


def test_every_shown_command_exists_with_its_options(capsys):
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    makefile = (ROOT / "Makefile").read_text()
    seen = 0
    for name, line in _commands():
        for part in re.split(r"\s*(?:&&|\|\||;)\s*", line):
            words = shlex.split(part)
            while words and "=" in words[0] and not words[0].startswith("-"):
                words = words[1:]  # VAR=value prefixes
            if not words:
                continue
            seen += 1
            tool, rest = words[0], words[1:]
            if tool == "hatraj":
                _help([rest[0]])
                helptext = capsys.readouterr().out
                for w in rest:
                    if w.startswith("--"):
                        assert w.split("=")[0] in helptext, (name, line, w)
            elif tool == "make":
                for target in rest:
                    assert re.search(rf"^{target}:", makefile, flags=re.M), (name, target)
            elif tool in ("python", "python3") and rest and rest[0].endswith(".py"):
                assert (ROOT / rest[0]).is_file(), (name, line)
            elif tool == "dvc" and "-S" in rest:
                for i, w in enumerate(rest):
                    if w == "-S":
                        key = rest[i + 1].split("=")[0]
                        section, k = key.split(".", 1)
                        assert k in params[section], (name, line, key)
    assert seen >= 20


def test_the_cheap_commands_run(tmp_path):
    """``hatraj scenes`` as the README shows it (a smaller --n), then ``hatraj export``'s
    refusal of a results file without a motion: real processes, exit codes as documented."""
    out = tmp_path / "scenes.jsonl"
    cmd = [sys.executable, "-m", "hatraj.cli", "scenes", "--n", "2", "--seed", "1"]
    res = subprocess.run([*cmd, "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert len(out.read_text().splitlines()) == 2 and "draws discarded" in res.stdout
    bad = tmp_path / "results.jsonl"
    bad.write_text(json.dumps({"scene_id": "x", "trajectory": None, "failure": "why"}) + "\n")
    res = subprocess.run(
        [sys.executable, "-m", "hatraj.cli", "export", str(bad), "--out", str(tmp_path / "m")],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and "no trajectory to export: why" in res.stderr
