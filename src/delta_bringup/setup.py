from glob import glob

from setuptools import find_packages, setup

package_name = 'delta_bringup'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # plain scripts, not console scripts: delta_ros.entry.start_command says why
        ('lib/' + package_name, ['bin/bringup', 'bin/demo', 'bin/simulate']),
        ('share/' + package_name + '/launch', ['launch/delta.launch.py']),
        # config/ is a link to the repository's top-level config/: the installed copy.
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + package_name + '/config/scenarios', sorted(glob('config/scenarios/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        "Composition of the Delta LADRC node graph: scenario to node parameters, the offline "
        "closed loop, bring-up and process supervision, network emulation, the demo, the "
        "launch file and the project's configuration."
    ),
    license='Apache-2.0',
)
