from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_daq_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob(package_name + '/config/*.yaml') + glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='armlab developers',
    maintainer_email='armlab@example.org',
    description=('DAQ bridge for the arm: simulated (MuJoCo / Table 2) and real (LabJack UE9, NI-DAQmx) '
                 'backends with safety.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'daq_bridge = arm_daq_bridge.node:main',
            'calibrate = arm_daq_bridge.calibrate_cli:main',
        ],
    },
)
