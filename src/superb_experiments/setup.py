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
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Super-B rig maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="Super-B experiment sequencing, recording, replay and analysis.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "analyze = superb_experiments.analysis.cli:main",
            "interface_probe = superb_experiments.interface_probe.node:main",
            "recorder = superb_experiments.recording.node:main",
            "replay = superb_experiments.replay.node:main",
            "recover_bag = superb_experiments.recording.recover:main",
            "merge_bag = superb_experiments.recording.merge:main",
            "sequencer = superb_experiments.sequencing.node:main",
            "run_experiment = superb_experiments.sequencing.run_experiment:main",
            "campaign = superb_experiments.sequencing.run_campaign:main",
            "identify = superb_experiments.identification.cli:main",
            "report = superb_experiments.report.cli:main",
            "export = superb_experiments.export.cli:main",
            "bringup = superb_experiments.bringup.cli:main",
            "live_view = superb_experiments.live_view.node:main",
        ],
    },
)
