from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_description'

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
        ],
    },
)
