"""Install rules for superb_drivers (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "superb_drivers"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*")),
        (f"share/{PACKAGE}/as_built", glob(f"{PACKAGE}/as_built/*.yaml")),
    ],
    package_data={PACKAGE: ["as_built/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Super-B rig maintainers",
    maintainer_email="maintainers@users.noreply.github.com",
    description="Super-B drives (CiA 402 over CANopen), load-cell DAQ and simulated devices.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "loadcell_node = superb_drivers.loadcell_node.node:main",
            "sim_daq = superb_drivers.sim_rig.daq:main",
            "drive_node = superb_drivers.drive_node.node:main",
            "sim_rig = superb_drivers.sim_rig.node:main",
            "sim_drives = superb_drivers.sim_rig.drives:main",
            "sim_devices = superb_drivers.sim_rig.devices:main",
            "commission = superb_drivers.commissioning.cli:main",
        ],
        # python-can finds these through this group: can.Bus(interface="unix", channel=path)
        "can.interface": [
            "unix = superb_drivers.drive.bus:UnixSocketBus",
            "unix-p2p = superb_drivers.drive.peer_bus:PeerSocketBus",
        ],
    },
)
