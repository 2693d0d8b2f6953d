from setuptools import find_packages, setup

package_name = 'delta_studies'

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
        "Many runs of the Delta LADRC graph and its offline twin: the Dask engine, the "
        "experiment matrix, Monte Carlo, the offline studies, the frontier, the delay study "
        "and the benchmarks."
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'experiment = delta_studies.experiment:main',
            'evaluate = delta_studies.evaluate:main',
            'studies = delta_studies.studies:main',
            'bench_graph = delta_studies.bench.graph:main',
            'bench_model = delta_studies.bench.model:main',
            'bench_realtime = delta_studies.bench.realtime:main',
            'bench_recorder = delta_studies.bench.recorder:main',
        ],
    },
)
