"""ament_python package gait_trainer; also installs with plain pip."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gait_trainer"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    # the presets ship inside the package (read with --paper), and where ROS tools look for
    # them; the launch file is where `ros2 launch gait_trainer climber.launch.py` finds it
    package_data={PACKAGE: ["presets/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob(PACKAGE + "/presets/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    maintainer="climber maintainers",
    maintainer_email="climber@example.org",
    description="GA and Q-learning runs, in-process experiments, the trainer node, launcher, recorder and replay.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "trainer_node = gait_trainer.graph.trainer_node:script",
        "launch = gait_trainer.launch:main",
        "experiment = gait_trainer.experiment:main",
        "replay = gait_trainer.bags.player:main",
        "bag = gait_trainer.bags.cli:main",
        "bench = gait_trainer.bench.report:main",
        "study = gait_trainer.studies.ga_study:main",
        "q_study = gait_trainer.studies.q_study:main",
    ]},
)
