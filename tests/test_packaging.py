"""The built wheel holds one top-level package, spo_des, with every sub-package in it,
and carries what its commands need outside the source tree: installed into a clean
virtual environment, away from this checkout, it runs an episode of handover whose
result bytes are those this checkout gives."""

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from helpers import ROOT


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> tuple[Path, str]:
    """The wheel ``pip wheel`` builds from this tree (no network: no build isolation),
    and what the build printed (verbose)."""
    out = tmp_path_factory.mktemp("wheel")
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-v",
         "-w", str(out), str(ROOT)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (wheel,) = out.glob("spo_des-*.whl")
    return wheel, built.stdout + built.stderr


@pytest.fixture(scope="module")
def wheel(build) -> Path:
    return build[0]


def test_the_wheel_builds_without_a_setuptools_warning(build):
    """The src layout gives setuptools no folder that shadows the package, and every
    package under src/ is found (spo_des.schema was left out when they were listed)."""
    wheel, log = build
    assert "BuildBackendWarning" not in log and "SetuptoolsDeprecationWarning" not in log
    names = zipfile.ZipFile(wheel).namelist()
    packages = {p.parent.relative_to(ROOT / "src").as_posix()
                for p in (ROOT / "src" / "spo_des").rglob("__init__.py")}  # fmt: skip
    assert {package for package in packages if f"{package}/__init__.py" in names} == packages


def test_wheel_holds_spo_des_models_and_analysis_only_under_spo_des(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names if not name.startswith("spo_des-")}
    assert tops == {"spo_des"}
    assert "spo_des/models/runtime/oracle.py" in names
    assert "spo_des/analysis/report.py" in names
    assert "spo_des/py.typed" in names
    assert "spo_des/robot/tasks/stack_blocks.py" in names


def test_the_bench_finds_its_scenarios_in_an_installed_wheel(wheel, tmp_path):
    """Installed away from the source tree, the bench loads the scenarios it runs."""
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q",
         "--target", str(site), str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    code = (
        "import spo_des, spo_des.tools.bench as b; from spo_des.scenario import load_scenario; "
        "print(spo_des.__file__); "
        "print(load_scenario(b.SCENARIO).name, load_scenario(b.SWEEP, b.SWEEP_OVERRIDES).name)"
    )
    # The wheel's copy comes first on the path, and the run starts outside the tree.
    env = {**os.environ, "PYTHONPATH": str(site)}
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    where, names = result.stdout.strip().splitlines()
    assert where.startswith(str(site))
    assert names == "paper_oracle handover"


def test_the_console_script_is_declared(tmp_path):
    text = (ROOT / "pyproject.toml").read_text()
    assert 'spo-des = "spo_des.cli:main"' in text
    result = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "list"], capture_output=True, text=True,
        cwd=ROOT, check=True,
    )  # fmt: skip
    assert "stack_blocks" in result.stdout
    assert "spo" in result.stdout


#: handover's first episode (its first strategy, replicate 0), shortened.
EPISODE = ["--set", "replicates=1", "--set", "strategies={blocking: {}}",
           "--set", "report.baselines=[blocking]",
           "--set", "control.max_steps=60", "--set", "edge.calibration.episodes=1"]  # fmt: skip


@pytest.fixture(scope="module")
def clean_venv(wheel, tmp_path_factory) -> Path:
    """A new virtual environment holding the wheel and no editable install of it.

    Its dependencies are the dev environment's, as a plain path entry (a ``.pth`` line
    naming that site-packages): no download and no second install of torch, and the
    dev environment's own ``.pth`` files, the editable install's among them, are not run
    (only a site folder's are), so nothing maps ``spo_des`` to this checkout.
    """
    venv = tmp_path_factory.mktemp("venv") / "clean"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    purelib = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = subprocess.run([str(python), "-c", purelib], check=True, capture_output=True,
                          text=True).stdout.strip()  # fmt: skip
    dev = sysconfig.get_paths()["purelib"]
    Path(site, "dev_dependencies.pth").write_text(dev + "\n")
    return venv


def test_the_installed_wheel_imports_from_its_own_site_packages(clean_venv, tmp_path):
    code = (
        "import sys, spo_des, spo_des.scenario, spo_des.schema.fields, spo_des.cli; "
        "print(spo_des.__file__); print('\\n'.join(sys.path))"
    )
    result = subprocess.run([str(clean_venv / "bin" / "python"), "-c", code], cwd=tmp_path,
                            capture_output=True, text=True, env=_outside_env())  # fmt: skip
    assert result.returncode == 0, result.stderr
    where, *path = result.stdout.splitlines()
    assert where.startswith(str(clean_venv)), where
    assert str(ROOT / "src") not in path and str(ROOT) not in path


def _outside_env() -> dict[str, str]:
    """This environment without anything that points a child at the checkout."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}


def test_the_installed_wheel_runs_handovers_first_episode_as_the_checkout_does(
    clean_venv, tmp_path
):
    from spo_des.scenario import load_scenario
    from spo_des.study.run import run_scenario

    shipped = subprocess.run(
        [str(clean_venv / "bin" / "python"), "-c",
         "import spo_des.tools.bench as b; print(b.shipped_scenario('handover.yaml'))"],
        cwd=tmp_path, capture_output=True, text=True, check=True, env=_outside_env(),
    ).stdout.strip()  # fmt: skip
    assert shipped.startswith(str(clean_venv))
    out = tmp_path / "run"
    run = subprocess.run(
        [str(clean_venv / "bin" / "spo-des"), "run", shipped, "--out", str(out), "--jobs", "1",
         "--no-report", *EPISODE],
        cwd=tmp_path, capture_output=True, text=True, env=_outside_env(), timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "pybullet build time" not in run.stderr
    overrides = [word for word in EPISODE if word != "--set"]
    here = tmp_path / "checkout"
    run_scenario(load_scenario(ROOT / "scenarios" / "handover.yaml", overrides), here, jobs=1,
                 report=False)  # fmt: skip
    for name in ("episodes.parquet", "ticks.parquet"):
        assert (out / name).read_bytes() == (here / name).read_bytes(), name
