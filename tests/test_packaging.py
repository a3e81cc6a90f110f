"""The built distribution maps models/ and analysis/ under spo_des, never top level."""

import subprocess
import sys
import zipfile

from helpers import ROOT


def test_wheel_holds_spo_des_models_and_analysis_only_under_spo_des(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("spo_des-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names if not name.startswith("spo_des-")}
    assert tops == {"spo_des"}
    assert "spo_des/models/oracle.py" in names
    assert "spo_des/analysis/report.py" in names
    assert "spo_des/py.typed" in names
    assert "spo_des/robot/tasks/stack_blocks.py" in names


def test_the_console_script_is_declared(tmp_path):
    text = (ROOT / "pyproject.toml").read_text()
    assert 'spo-des = "spo_des.cli:main"' in text
    result = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "list"], capture_output=True, text=True,
        cwd=ROOT, check=True,
    )  # fmt: skip
    assert "stack_blocks" in result.stdout
    assert "spo" in result.stdout
