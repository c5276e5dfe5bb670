from glob import glob

from setuptools import find_packages, setup

PACKAGE = "archimede_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The model's C sources (generated and runtime) are compiled lazily at first use; the drop data
    # is the packaged real measurement.
    package_data={PACKAGE: ["model/_generated/*.c", "model/_generated/*.h", "model/_generated/*.md",
                            "model/native/*.c", "model/native/*.h", "studies/data/drop-test-experiment/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/terrains", glob("terrains/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Archimede stack maintainers",
    maintainer_email="archimede-stack@users.noreply.github.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={"console_scripts": ["sim_serve = archimede_sim.cli:serve_main"]},
)
