from setuptools import find_packages, setup

package_name = 'swingboard_controller'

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
    description='Therapy trajectory generator, model-based controller and safety monitor nodes of the swingboard bed.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'trajectory_generator = swingboard_controller.trajectory_node:main',
            'controller = swingboard_controller.controller_node:main',
            'safety_monitor = swingboard_controller.safety_node:main',
        ],
    },
)
