from setuptools import find_packages, setup

package_name = 'swingboard_recorder'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='swingboard developers',
    maintainer_email='dev@swingboard.invalid',
    description='Session recording of the swingboard bed to rosbag2-layout MCAP, replay and session reports.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'recorder = swingboard_recorder.recorder_node:main',
            'swingboard-replay = swingboard_recorder.replay:main',
            'swingboard-report = swingboard_recorder.report:main',
            'swingboard-bag = swingboard_recorder.reindex:main',
        ],
    },
)
