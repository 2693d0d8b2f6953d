from setuptools import find_packages, setup

package_name = 'delta_ladrc'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The repository's configuration, so that an installed node finds its defaults.
        ('share/' + package_name + '/config', ['../../config/controllers.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description='LADRC and PID joint controllers, tuning and the controller node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller = delta_ladrc.controller_node:main',
            'tune = delta_ladrc.tune:main',
        ],
    },
)
