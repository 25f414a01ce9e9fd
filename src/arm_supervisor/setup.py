from glob import glob

from setuptools import find_packages, setup

package_name = 'arm_supervisor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob(package_name + '/config/*.yaml') + glob('config/*.yaml')
         + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='armlab developers',
    maintainer_email='armlab@example.org',
    description=(
        'Open-loop supervisor, recorder, replay, echo '
        'and the FEM-vs-DBM comparison report.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'move = arm_supervisor.move_node:main',
            'identify = arm_supervisor.identify_node:main',
            'recorder = arm_supervisor.recorder_node:main',
            'topic = arm_supervisor.topic_cli:main',
            'bag = arm_supervisor.bag_cli:main',
            'service = arm_supervisor.service_cli:main',
            'param = arm_supervisor.param_cli:main',
            'node = arm_supervisor.node_cli:main',
            'interface = arm_supervisor.interface_cli:main',
            'compare = arm_supervisor.compare_cli:main',
            'graph = arm_supervisor.graph_cli:main',
            'study = arm_supervisor.study_cli:main',
            'foxglove_bridge = arm_supervisor.foxglove_node:main',
            'dds_profile = arm_supervisor.ddsprofile:main',
        ],
    },
)
