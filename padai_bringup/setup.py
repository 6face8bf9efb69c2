from glob import glob

from setuptools import setup

package_name = 'padai_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},  # colcon test runs pytest on test/
    zip_safe=True,
    maintainer='Pad-AI maintainers',
    maintainer_email='maintainers@users.noreply.padai.example',
    description='Pad-AI bringup: stack orchestrator, Rerun visualisation, bag record and replay.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'viz_node = padai_bringup.viz_node:main',
            'record_node = padai_bringup.record_node:main',
            'replay_node = padai_bringup.replay_node:main',
        ],
    },
)
