from glob import glob

from setuptools import find_packages, setup

package_name = 'delta_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The repository's configuration, so that an installed node finds its defaults.
        ('share/' + package_name + '/config', ['../../config/robot.yaml']),
        ('share/' + package_name + '/config/scenarios', sorted(glob('../../config/scenarios/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description='Delta robot model, plant simulator, bags and analysis',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = delta_sim.plant_node:main',
            'recorder = delta_sim.recorder_node:main',
            'replay = delta_sim.replay_node:main',
            'analyze = delta_sim.analysis.cli:main',
            'reindex = delta_sim.bag.reindex:main',
        ],
    },
)
