"""The one build step the metadata in pyproject.toml cannot say: ship dbc/amt.dbc inside the wheel.

dbc/amt.dbc stays the one source of the bus contract; building copies it to ``hilbus/dbc/amt.dbc`` in the
wheel, where ``hilbus.bus.codec.DEFAULT_DBC`` finds it in an installed package. An editable install and a
source tree read the checkout's dbc/amt.dbc directly.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

CONTRACT = Path("dbc") / "amt.dbc"


class BuildPyWithContract(build_py):
    """build_py, then the contract file into the built hilbus package."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / "hilbus" / "dbc"
        self.mkpath(str(target))
        self.copy_file(str(CONTRACT), str(target / CONTRACT.name))


setup(cmdclass={"build_py": BuildPyWithContract})
