from setuptools import find_packages, setup

package_name = 'delta_analysis'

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
        "Analysis of runs from bags or offline results: tracking, effort and disturbance-estimate "
        "metrics, the paper's figures, reports, and the analyze tool."
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'analyze = delta_analysis.cli:main',
        ],
    },
)
