from setuptools import find_packages, setup

package_name = 'delta_ros'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Delta LADRC maintainers',
    maintainer_email='maintainers@delta-ladrc.dev',
    description=(
        "The one ROS 2 adapter layer of the project's nodes: parameter declaration from ParamSpec "
        "tables, QoS profiles, the lean spin loop, stop and signal handling, stamps, runtime "
        "parameter changes; the param, topic and node tools."
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'param = delta_ros.param_cli:main',
            'topic = delta_ros.graph_cli:main_topic',
            'node = delta_ros.graph_cli:main_node',
        ],
    },
)
