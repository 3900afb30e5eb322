"""Build hook of the dualarm project; all metadata is in pyproject.toml.

Only reason this file exists: setuptools' PEP 660 ``editable_wheel`` command installs the
non-editable parts of a project (headers, scripts, data) with ``_run_install(category)``, which
looks for ``Distribution.has_<category>()``. Distribution spells the data check
``has_data_files()``, so ``has_data`` is never found and an editable install (``pip install -e .``,
what ``make`` does) silently leaves out every ``data-files`` entry, i.e. the whole ament layout
(``share/<pkg>/package.xml``, the resource-index markers, ``lib/<pkg>/<exe>``). Giving the
distribution a ``has_data`` makes editable installs copy the data files exactly like a regular
install does. Checked with setuptools 84; ``tests/architecture/test_ament_layout.py`` fails when
the layout is
missing from the installed prefix.
"""

from setuptools import setup
from setuptools.dist import Distribution


class _Distribution(Distribution):
    def has_data(self) -> bool:
        return self.has_data_files()


setup(distclass=_Distribution)
