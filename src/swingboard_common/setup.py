from setuptools import find_packages, setup

package_name = 'swingboard_common'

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
    description='Shared ROS 2 plumbing of the swingboard nodes: topic and service names, QoS, parameter declaration, node entry points.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
