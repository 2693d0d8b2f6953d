from setuptools import find_packages, setup

package_name = 'delta_description'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # node executables: plain scripts, not console-script wrappers (delta_ros.entry)
        ('lib/' + package_name, ['bin/live_view']),
        ('share/' + package_name + '/urdf', ['urdf/delta.urdf']),
        ('share/' + package_name + '/rviz', ['rviz/delta.rviz']),
        ('share/' + package_name + '/foxglove', ['foxglove/delta_layout.json']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        'The Delta robot description (URDF generated from config/robot.yaml), its RViz and '
        'Foxglove layouts, and the live view (a Foxglove WebSocket server of the running graph).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'urdf = delta_description.urdf_cli:main',
        ],
    },
)
