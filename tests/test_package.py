"""The package as `pip install .` leaves it: built into a wheel, installed into a folder of its
own, and run from another working directory, where no checkout of the sources is."""
import pathlib
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from conftest import cache_env

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "morpholander_jax"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel, site folder, an empty working directory) for a wheel built from a copy of the
    sources, so that the build's build/ and egg-info stay out of the checkout."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(PACKAGE, src / "morpholander_jax", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(ROOT / "pyproject.toml", src)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist"), str(src)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr  # needs setuptools >= 70.1: `make install`
    (wheel,) = (tmp / "dist").glob("morpholander_jax-*.whl")
    site = tmp / "site"
    done = subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    cwd = tmp / "elsewhere"
    cwd.mkdir()
    return wheel, site, cwd


def _run(installed, *args, timeout=300):
    _, site, cwd = installed
    env = cache_env(PYTHONPATH=str(site))  # the installed copy only, not the checkout
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_wheel_holds_the_models_and_the_experiments(installed):
    names = set(zipfile.ZipFile(installed[0]).namelist())
    for folder, pattern in (("models", "*.xml"), ("experiments", "*.py")):
        files = sorted((PACKAGE / folder).glob(pattern))
        assert files, folder
        for f in files:
            assert f"morpholander_jax/{folder}/{f.name}" in names


def test_runs_the_installed_copy(installed):
    proc = _run(installed, "-c", "import morpholander_jax.sim.scene as s; print(s.__file__); print(s.MODELS)")
    assert proc.returncode == 0, proc.stderr
    module, models = proc.stdout.split()
    assert pathlib.Path(module).is_relative_to(installed[1]) and pathlib.Path(models).is_relative_to(installed[1])


def test_help_and_shipped_experiments_from_another_folder(installed):
    for args in (["--help"], ["demo", "--help"], ["train", "--help"]):
        proc = _run(installed, "-m", "morpholander_jax", *args)
        assert proc.returncode == 0 and proc.stdout.startswith("usage: "), proc.stderr
    # train without --config loads the default experiment (cpu here) from the package; the bad key
    # then stops it, so the error shows the file was found and read
    for config in ([], ["--config", "gpu_aero"]):
        proc = _run(installed, "-m", "morpholander_jax", "train", *config, "--set", "bogus=1")
        errors = [line for line in proc.stderr.splitlines() if "error" in line]
        assert proc.returncode == 2 and len(errors) == 1
        assert errors[0].startswith("morpholander_jax train: error: unknown config key 'bogus'")
    proc = _run(installed, "-m", "morpholander_jax", "train", "--config", "nope")
    assert proc.returncode == 2
    assert "--config nope: no such file (shipped experiments: cpu, gpu, gpu_aero, sweep_cpu, sweep_gpu)" in proc.stderr


def test_demo_from_another_folder(installed):
    proc = _run(installed, "-m", "morpholander_jax", "demo", "--seconds", "0.3", "--out", "demo")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = installed[2] / "demo"
    assert (out / "demo.png").stat().st_size > 0 and (out / "config.json").is_file()
    assert np.load(out / "trajectory.npz")["t"].shape == (150,)  # 0.3 s at the 500 Hz physics rate
