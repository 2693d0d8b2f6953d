from setuptools import find_packages, setup

package_name = 'delta_sim'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # node executables: plain scripts, not console-script wrappers (delta_ros.entry)
        ('lib/' + package_name, ['bin/plant']),
        # config/ files are links to the repository's top-level config/.
        (
            'share/' + package_name + '/config',
            ['config/robot.yaml', 'config/node_defaults.yaml'],
        ),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        'Delta parallel robot model (parameters, kinematics, dynamics, friction, disturbances, '
        'sensor), the plant and the plant simulator node.'
    ),
    license='Apache-2.0',
)
