"""The build step pyproject.toml cannot declare: the shipped models, scenarios and campaigns as package data.

They stay at the top of the checkout (where users and the docs look for them); a wheel (``pip install .``,
``pip install git+URL``, an index) copies them into ``mjtrack/_shipped/``, where ``mjtrack.support.shipped`` finds them
when there is no checkout beside the package. The editable install reads them in place.
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("models", "scenarios", "campaigns")


class BuildWithShippedFiles(build_py):
    def run(self):
        super().run()
        if self.editable_mode:  # mjtrack.support.shipped reads the checkout's own directories
            return
        here = os.path.dirname(os.path.abspath(__file__))
        for name in SHIPPED:
            self.copy_tree(os.path.join(here, name), os.path.join(self.build_lib, "mjtrack", "_shipped", name))


setup(cmdclass={"build_py": BuildWithShippedFiles})
