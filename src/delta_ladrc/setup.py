from setuptools import find_packages, setup

package_name = 'delta_ladrc'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # node executables: plain scripts, not console-script wrappers (delta_ros.entry)
        ('lib/' + package_name, ['bin/controller', 'bin/controllers']),
        # config/ files are links to the repository's top-level config/.
        (
            'share/' + package_name + '/config',
            ['config/controllers.yaml', 'config/node_defaults.yaml'],
        ),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        'Linear active disturbance rejection (LADRC) and PID joint controllers, observer, tuning '
        'and stability analysis, the tune tool and the per-joint controller node.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tune = delta_ladrc.tune:main',
        ],
    },
)
