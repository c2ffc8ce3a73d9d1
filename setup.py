"""Package layout: the repository's top-level folders install as subpackages of the one name `graspstudio`.

The user keeps `core/`, `studio/` and `assets/` at the top of the repository; setuptools' `package_dir`
maps them to `graspstudio.core`, `graspstudio.studio` and `graspstudio.assets` (an implicit namespace
`graspstudio`, so no other top-level name is installed). Everything else is in pyproject.toml.
"""

from setuptools import find_packages, setup

FOLDERS = {"core": "graspstudio.core", "studio": "graspstudio.studio", "assets": "graspstudio.assets"}

packages = []
for folder, name in FOLDERS.items():
    packages.append(name)
    packages += [f"{name}.{sub}" for sub in find_packages(where=folder)]

setup(package_dir={name: folder for folder, name in FOLDERS.items()}, packages=packages)
