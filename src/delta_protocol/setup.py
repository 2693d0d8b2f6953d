from setuptools import find_packages, setup

package_name = 'delta_protocol'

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
        'How a run starts, steps and ends, without ROS: names, participants, the start gate, '
        'the step sources, the watchdog, the run end and its verdicts.'
    ),
    license='Apache-2.0',
)
