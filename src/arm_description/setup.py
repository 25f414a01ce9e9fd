import os
import sys
from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_description'
URDF_FILE = 'urdf/armlab_arm.urdf'


def generate_urdf_file():
    """Write urdf/armlab_arm.urdf from config/arm.yaml (REP 103 form) when it differs."""
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    try:
        from arm_description.params import load_arm
        from arm_description.urdf import generate_urdf
        text = generate_urdf(load_arm(os.path.join(here, package_name, 'config', 'arm.yaml')), rep103=True)
    finally:
        sys.path.remove(here)
    path = os.path.join(here, URDF_FILE)
    old = None
    if os.path.isfile(path):
        with open(path, encoding='utf-8') as f:
            old = f.read()
    if old != text:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'w', encoding='utf-8') as f:
            f.write(text)


generate_urdf_file()

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'arm_description': ['config/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob(package_name + '/config/*.yaml') + glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', [URDF_FILE]),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='armlab developers',
    maintainer_email='armlab@example.org',
    description=(
        'Parameters, URDF, kinematics and trajectory planning of the '
        'armlab 4-DOF arm (Sayed et al. 2018).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'kinematics = arm_description.kinematics_cli:main',
            'description_publisher = arm_description.description_node:main',
        ],
    },
)
