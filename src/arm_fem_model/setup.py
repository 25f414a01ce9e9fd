from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_fem_model'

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
    description=('Finite-element inverse dynamics (section 4, corrected), motor model eq. 18-19 '
                 'and the FEM feedforward node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fem_feedforward = arm_fem_model.node:main',
            'fem_offline = arm_fem_model.offline:main',
        ],
    },
)
