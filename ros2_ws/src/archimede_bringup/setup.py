from glob import glob

from setuptools import find_packages, setup

PACKAGE = "archimede_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml") + glob("config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Archimede stack maintainers",
    maintainer_email="archimede-stack@users.noreply.github.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "archimede = archimede_bringup.cli:main",
        "robot_state = archimede_bringup.view.state_node:main",
        "view = archimede_bringup.view.bridge_node:main",
    ]},
)
