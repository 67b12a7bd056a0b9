# Used by catkin_python_setup(); do not run directly (catkin installs the package).
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=['pr2_perception', 'pr2_perception.perception', 'pr2_perception.perception.backends',
              'pr2_perception.training', 'pr2_perception.manipulation', 'pr2_perception.evaluation',
              'pr2_perception.sim', 'pr2_perception.ros', 'pr2_perception.cli'],
    package_data={'pr2_perception.sim': ['data/*.urdf']},
    package_dir={'': 'src'},
))
