"""Install rules for superb_kinematics (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "superb_kinematics"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/params", glob(f"{PACKAGE}/params/*.yaml")),
    ],
    package_data={PACKAGE: ["params/*.yaml"]},
    install_requires=["setuptools", "numpy", "pyyaml", "ruckig"],
    zip_safe=True,
    maintainer="Super-B rig maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="Super-B mechanism model and the node serving it.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "model_report = superb_kinematics.model_report:main",
            "predict = superb_kinematics.predict:main",
            "kinematics_node = superb_kinematics.kinematics_node.node:main",
        ],
    },
)
