from setuptools import find_packages, setup

package_name = 'delta_bag'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # node executables: plain scripts, not console-script wrappers (delta_ros.entry)
        ('lib/' + package_name, ['bin/record', 'bin/replay']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        'rosbag2-compatible MCAP bags (the Jazzy layout): writer, reader, metadata.yaml, message '
        'definitions, reindex; the record and replay nodes.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'reindex = delta_bag.reindex:main',
            'info = delta_bag.info:main',
        ],
    },
)
