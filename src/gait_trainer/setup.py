"""ament_python package gait_trainer; also installs with plain pip."""
from setuptools import find_packages, setup

PACKAGE = "gait_trainer"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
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
