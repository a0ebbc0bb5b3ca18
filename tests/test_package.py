"""The package a robot stack installs: ``python -m build`` makes an sdist and a wheel; the
wheel, installed into a fresh venv, plans from a folder holding only a checkpoint."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile

import pytest

from tests.conftest import ROOT


@pytest.mark.slow
def test_the_wheel_installs_and_plans_in_an_empty_folder(ckpts, tmp_path):
    dist = tmp_path / "dist"
    # the sdist first, then the wheel built from it (build's default); no network
    subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(ROOT)],
        check=True,
        capture_output=True,
    )
    wheels, sdists = sorted(dist.glob("*.whl")), sorted(dist.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1
    names = zipfile.ZipFile(wheels[0]).namelist()
    assert "hatraj/params.yaml" in names and "hatraj/evaluation/viewer.js" in names
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheels[0]).read(meta).decode()
    assert "License-Expression: BSD-3-Clause" in text
    assert any(n.endswith(".dist-info/entry_points.txt") for n in names)

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(wheels[0]),
        ],
        check=True,
    )
    # the dependencies from this environment, as a site dir after the venv's own (the
    # wheel's hatraj comes first; asserted below)
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    with open(os.path.join(site, "deps.pth"), "w") as fh:
        fh.write(f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")

    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ckpts[0] / "consistency-jerk.ckpt", work / "model.ckpt")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"

    def run(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(venv / "bin" / "hatraj"), *argv],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
        )

    where = subprocess.run(
        [str(py), "-c", "import hatraj; print(hatraj.__file__)"],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert where.startswith(str(venv)), where
    r = run("scenes", "--n", "2", "--seed", "31", "--out", "s.jsonl")
    assert r.returncode == 0, r.stderr
    r = run(
        "plan",
        "s.jsonl",
        "--checkpoint",
        "model.ckpt",
        "--device",
        "cpu",
        "--fallback",
        "rrtconnect",
        "--out",
        "r.jsonl",
    )
    assert r.returncode in (0, 1), r.stderr
    rows = [json.loads(x) for x in (work / "r.jsonl").read_text().splitlines()]
    sid = next(x["scene_id"] for x in rows if x["trajectory"] is not None)
    for fmt, out in (("urscript", "m.script"), ("rosbag2", "bag")):
        r = run("export", "r.jsonl", "--scene-id", sid, "--format", fmt, "--out", out)
        assert r.returncode == 0, r.stderr
    assert (work / "bag" / "metadata.yaml").is_file()
    assert sorted(p.name for p in work.iterdir()) == [
        "bag",
        "m.script",
        "model.ckpt",
        "r.jsonl",
        "s.jsonl",
    ]
