"""Install rules for superb_experiments (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "superb_experiments"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/plans", glob("plans/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Super-B rig maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="Super-B experiment sequencing, recording, replay and analysis.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "analyze = superb_experiments.analyze:main",
            "interface_probe = superb_experiments.interface_probe:main",
            "recorder = superb_experiments.recorder:main",
            "replay = superb_experiments.replay:main",
            "recover_bag = superb_experiments.recover_bag:main",
            "sequencer = superb_experiments.sequencer:main",
            "run_experiment = superb_experiments.run_experiment:main",
            "campaign = superb_experiments.campaign:main",
            "export = superb_experiments.export.cli:main",
        ],
    },
)
