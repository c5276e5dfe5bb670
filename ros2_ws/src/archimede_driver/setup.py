from setuptools import Extension, find_packages, setup

PACKAGE = "archimede_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    # The packet CRC in C (protocol.crc16 in Python is the reference and the fallback).
    ext_modules=[Extension(f"{PACKAGE}._crc", [f"{PACKAGE}/native/crc.c"], extra_compile_args=["-O2"])],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Archimede stack maintainers",
    maintainer_email="archimede-stack@users.noreply.github.com",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "driver_node = archimede_driver.node:main",
            "fakebus = archimede_driver.fakebus_cli:main",
        ]
    },
)
