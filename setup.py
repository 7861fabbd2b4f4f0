"""Install rules for robodyn_ros (ament_python): executables go to lib/robodyn_ros."""

from glob import glob
import importlib
import os
import sys

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install_scripts import install_scripts

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
# The source tree's module (standard library only), at install time.
launchers = importlib.import_module('robodyn_ros.cli.launchers')

PACKAGE = 'robodyn_ros'
CONSOLE_SCRIPTS = [
    'sim_node = robodyn_ros.cli.entry:sim_node',
    'drive = robodyn_ros.cli.entry:drive',
    'record = robodyn_ros.cli.entry:record',
    'replay = robodyn_ros.cli.replay:main',
    'regress = robodyn_ros.cli.regress:main',
    'plot = robodyn_ros.cli.plot:main',
    'recover = robodyn_ros.cli.recover:main',
    'view = robodyn_ros.cli.view:main',
]


class _Launchers:
    """
    Write the scripts of robodyn_ros.cli.entry as launchers that block the stop signals.

    So a SIGINT / SIGTERM / SIGHUP during the interpreter's start-up stays pending for the
    executable's own handling (robodyn_ros/cli/launchers.py). Mixed into both commands that
    write console scripts: install_scripts (setup.py install, colcon build) and develop
    (pip install -e, colcon build --symlink-install).
    """

    def write_script(self, script_name, contents, *args, **kwargs):
        """Write setuptools' script, or the launcher in its place."""
        contents = launchers.adapt(script_name, contents, CONSOLE_SCRIPTS)
        return super().write_script(script_name, contents, *args, **kwargs)


class InstallScripts(_Launchers, install_scripts):
    """setuptools' install_scripts, with the launchers."""


class Develop(_Launchers, develop):
    """setuptools' develop, with the launchers."""


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.pgm')
         + glob('config/*.rviz') + glob('config/*.json')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='robodyn_ros developers',
    maintainer_email='robodyn@example.com',
    description='Kinematic wheeled-robot simulator for ROS 2 Jazzy',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
    cmdclass={'install_scripts': InstallScripts, 'develop': Develop},
)
