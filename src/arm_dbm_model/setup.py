from glob import glob

from setuptools import find_packages, setup

package_name = "arm_dbm_model"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob(package_name + "/config/*.yaml") + glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="armlab developers",
    maintainer_email="armlab@example.org",
    description=(
        "Data-based models: SRIV, structure search, SDP models, inversion and the DBM feedforward node."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dbm_feedforward = arm_dbm_model.node:main",
            "dbm_identify = arm_dbm_model.identify_cli:main",
        ],
    },
)
