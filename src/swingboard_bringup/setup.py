from setuptools import find_packages, setup

package_name = 'swingboard_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['panel_static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', ['launch/bed.launch.py']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='swingboard developers',
    maintainer_email='dev@swingboard.invalid',
    description='Bring-up of the whole swingboard bed (one command) and the swingboard CLI for systems without ros2cli.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'swingboard = swingboard_bringup.cli:main',
            'swingboard-session = swingboard_bringup.bringup:main',
        ],
    },
)
