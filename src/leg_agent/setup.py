"""ament_python package leg_agent; also installs with plain pip."""
from setuptools import find_packages, setup

PACKAGE = "leg_agent"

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
    description="Per-leg controllers (classifier system, Q-table) and the leg agent node.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "leg_node = leg_agent.leg_node:script",
    ]},
)
