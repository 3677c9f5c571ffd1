from glob import glob

from setuptools import find_packages, setup

package_name = 'swingboard_view'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/description/urdf', glob('description/urdf/*')),
        ('share/' + package_name + '/description/foxglove', glob('description/foxglove/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='swingboard developers',
    maintainer_email='dev@swingboard.invalid',
    description='The bed seen: URDF and TF of the linkage, and a Foxglove WebSocket server for the live view.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'linkage_state_publisher = swingboard_view.linkage_state_node:main',
            'foxglove_bridge = swingboard_view.foxglove_node:main',
            'swingboard-description = swingboard_view.description:main',
        ],
    },
)
