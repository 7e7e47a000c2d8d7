"""Installed from a wheel into a clean virtual environment, pendulab is one import name.

Beside PyPI's ``circuits`` (a web framework) and a student's stray ``analysis.py`` and
``cosim.py`` in the working directory, the CLI and ``import pendulab`` still work, ``netlists
--check`` compares against the decks shipped in the package, and ``netlists`` writes into the
working directory's ``netlists/``, never into site-packages.
"""
from __future__ import annotations

import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


def _run(cmd, cwd, timeout=300):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    built = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp / "dist")], tmp)
    assert built.returncode == 0, built.stderr
    wheel = next((tmp / "dist").glob("pendulab-*.whl"))
    env_dir = tmp / "venv"
    # a clean environment without a pip of its own (ensurepip's, about 5 s of CPU): this process's pip
    # installs into it (``--python``), the wheel with its dependencies from its metadata, beside PyPI's
    # circuits; --no-compile: the byte-compiling of every dependency's modules was about 28 s of CPU,
    # and the commands below compile what they import
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    got = _run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-compile", str(wheel),
                "circuits"], tmp, timeout=600)
    if got.returncode != 0 and "circuits" in got.stderr and "No matching distribution" in got.stderr:
        pytest.skip("PyPI's circuits package cannot be installed here (no registry)")
    assert got.returncode == 0, got.stderr
    work = tmp / "work"
    work.mkdir()
    (work / "analysis.py").write_text("raise ImportError('the stray analysis.py was imported')\n")
    (work / "cosim.py").write_text("raise ImportError('the stray cosim.py was imported')\n")
    return wheel, env_dir, work


def test_the_wheel_holds_pendulab_only(installed):
    from pendulab import __version__

    wheel, _, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"pendulab", f"pendulab-{__version__}.dist-info"}
    assert "pendulab/netlists/differentiator.cir" in names
    assert any(n.endswith("licenses/LICENSE") for n in names)


def test_cli_and_import_beside_pypi_circuits_and_stray_modules(installed):
    from pendulab import __version__

    _, env_dir, work = installed
    bin_ = env_dir / "bin"
    for cmd in ([str(bin_ / "pendulab"), "--version"], [str(bin_ / "python"), "-m", "pendulab", "--version"]):
        r = _run(cmd, work)
        assert r.returncode == 0 and r.stdout.strip() == f"pendulab {__version__}", r.stderr
    r = _run([str(bin_ / "python"), "-c", "import pendulab.cosim, pendulab.circuits, circuits; "
              "from pendulab.circuits import Differentiator; print(circuits.__file__); "
              "print(Differentiator.from_targets().R1)"], work)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert "site-packages/circuits/" in lines[0] and float(lines[1]) > 0
    r = _run([str(bin_ / "pendulab"), "design", "--model", "derived", "--json"], work)
    assert r.returncode == 0, r.stderr


def test_netlists_from_a_wheel(installed):
    _, env_dir, work = installed
    pendulab = str(env_dir / "bin" / "pendulab")
    r = _run([pendulab, "netlists", "--check"], work)
    assert r.returncode == 0 and "site-packages/pendulab/netlists" in r.stdout, r.stdout + r.stderr
    r = _run([pendulab, "netlists"], work)
    assert r.returncode == 0, r.stderr
    written = sorted(p.name for p in (work / "netlists").glob("*.cir"))
    assert "differentiator.cir" in written and "chain.cir" in written
    assert (work / "netlists" / "differentiator.cir").read_text() == (ROOT / "netlists" / "differentiator.cir").read_text()
    assert r.stdout.count(str(work / "netlists")) == len(written)
    r = _run([pendulab, "netlists", "--check", "--dir", str(work / "netlists")], work)
    assert r.returncode == 0, r.stderr
