"""ament_python package climber_msgs_py; also installs with plain pip."""
from setuptools import find_packages, setup

PACKAGE = "climber_msgs_py"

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
    description="The climber contract: topic names, QoS profiles, message layouts, typed codecs and configuration helpers.",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
