"""The workspace layout of the design card: four ament_python packages that pip and colcon build."""
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from helpers import ROOT

PACKAGES = ["climber_msgs_py", "climber_sim", "leg_agent", "gait_trainer"]
CORE_MODULES = ["climber_msgs_py.config", "climber_msgs_py.codec", "climber_msgs_py.layouts",
                "climber_sim.model", "climber_sim.stability", "climber_sim.lockstep",
                "leg_agent.agent", "gait_trainer.graph.inbox",
                "climber_sim.seeding", "leg_agent.classifier", "leg_agent.qlearning",
                "leg_agent.observation", "gait_trainer.ga", "gait_trainer.episode",
                "gait_trainer.ga_run", "gait_trainer.q_run", "gait_trainer.experiment"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_ament_python_skeleton(pkg):
    root = ROOT / "src" / pkg
    xml = ET.parse(root / "package.xml").getroot()
    assert xml.get("format") == "3"
    assert xml.findtext("name") == pkg
    assert xml.find("export").findtext("build_type") == "ament_python"
    assert (root / "resource" / pkg).is_file()
    cfg = (root / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{pkg}" in cfg and f"install_scripts=$base/lib/{pkg}" in cfg
    assert (root / pkg / "__init__.py").is_file()


def test_core_imports_no_rclpy():
    """The pure core must run where rclpy cannot even be imported."""
    code = ("import sys; sys.modules['rclpy'] = None\n"
            + "".join(f"import {m}\n" for m in CORE_MODULES)
            + "print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_bags_folder_is_ignored_but_present():
    assert (ROOT / "bags" / "README.md").is_file()
    r = subprocess.run(["git", "check-ignore", "-q", "bags/run/x_0.mcap"], cwd=ROOT)
    assert r.returncode == 0


#: (package, executable) of every node and CLI, for ``ros2 run``
CONSOLE_SCRIPTS = [("climber_sim", "sim_node"), ("leg_agent", "leg_node"),
                   ("gait_trainer", "trainer_node"), ("gait_trainer", "launch"),
                   ("gait_trainer", "experiment"), ("gait_trainer", "replay"),
                   ("gait_trainer", "bag"), ("gait_trainer", "bench"), ("gait_trainer", "study"),
                   ("gait_trainer", "q_study")]


@pytest.mark.skipif(shutil.which("colcon") is None and not
                    (ROOT / ".venv" / "bin" / "colcon").exists(), reason="colcon not installed")
@pytest.mark.slow
def test_colcon_builds_the_workspace(tmp_path):
    colcon = shutil.which("colcon") or str(ROOT / ".venv" / "bin" / "colcon")
    r = subprocess.run([colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths",
                        str(ROOT / "src"), "--build-base", str(tmp_path / "build"),
                        "--install-base", str(tmp_path / "install"),
                        "--metas", str(ROOT / "colcon.meta")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 packages finished" in r.stdout
    for pkg in PACKAGES:
        share = tmp_path / "install" / pkg / "share"
        assert (share / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (share / pkg / "package.xml").is_file()
        site = list((tmp_path / "install" / pkg / "lib").glob(f"python3*/site-packages/{pkg}"))
        assert site, f"{pkg} not installed as a Python package"
    # `ros2 run PKG EXE` runs install/PKG/lib/PKG/EXE: every node and CLI is there
    for pkg, exe in CONSOLE_SCRIPTS:
        assert (tmp_path / "install" / pkg / "lib" / pkg / exe).is_file(), (pkg, exe)
    # ... and an installed script runs from the installed packages (not this checkout's)
    paths = [str(p) for pkg in PACKAGES
             for p in (tmp_path / "install" / pkg / "lib").glob("python3*/site-packages")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    exe = tmp_path / "install" / "gait_trainer" / "lib" / "gait_trainer" / "experiment"
    r = subprocess.run([sys.executable, str(exe), "--population", "10", "--generations", "1",
                        "--quiet", "--json", str(tmp_path / "s.json")],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "s.json").read_text())["generations"] == 1
    r = subprocess.run([sys.executable, str(tmp_path / "install" / "leg_agent" / "lib" /
                                            "leg_agent" / "leg_node"),
                        "--ros-args", "-p", "legs:=5"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "legs" in r.stderr, r.stderr


def test_readme_documents_every_topic_of_the_contract():
    """The README links the contract page, and its topic table has a row for every topic."""
    from climber_msgs_py.topics import catalogue
    assert "(docs/contract.md)" in (ROOT / "README.md").read_text(), "README lacks docs/contract.md"
    page = (ROOT / "docs" / "contract.md").read_text()
    for t in catalogue(8):
        name = t.name
        for i in range(8):
            name = name.replace(f"leg_{i}/", "leg_<i>/")
        assert f"| `{name}` | `{t.type}`" in page, f"docs/contract.md lacks topic {name} ({t.type})"
