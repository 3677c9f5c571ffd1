from setuptools import find_packages, setup

package_name = 'swingboard_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/eds', ['eds/swingboard_drive.eds']),
        ('share/' + package_name + '/config', ['config/driver.yaml']),
        ('share/' + package_name + '/drives', ['drives/swingboard_emulated.yaml', 'drives/vendor_mrpm.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='swingboard developers',
    maintainer_email='dev@swingboard.invalid',
    description='CANopen CiA 402 servo driver of the swingboard bed, with an emulated drive and a simulated plant.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'driver = swingboard_driver.driver_node:main',
        ],
    },
)
