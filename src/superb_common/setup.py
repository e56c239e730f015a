"""Install rules for superb_common (ament_python)."""

from setuptools import find_packages, setup

PACKAGE = "superb_common"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Super-B rig maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="The Super-B node runner and shared command-line helpers.",
    license="Apache-2.0",
)
