from glob import glob

from setuptools import setup

package_name = 'padai_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.param.yaml')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},  # colcon test runs pytest on test/
    zip_safe=True,
    maintainer='Pad-AI maintainers',
    maintainer_email='maintainers@users.noreply.padai.example',
    description=('Pad-AI perception and planning nodes: visibility, prediction, the planner and '
                 'the safety gate.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'visibility_node = padai_planner.visibility_node:main',
            'prediction_node = padai_planner.prediction_node:main',
            'planner_node = padai_planner.planner_node:main',
            'gate_node = padai_planner.gate_node:main',
        ],
    },
)
