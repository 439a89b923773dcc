"""Build helpers named in mkdocs.yml: a griffe extension and a mkdocs hook.

* ``PackageDirs`` (griffe): griffe looks for a package's submodules in the package's own folder,
  but pyproject.toml's ``package-dir`` installs ``envs/`` and ``trainers/`` as
  ``rrcc_torch.envs`` and ``rrcc_torch.trainers``; the extension loads each mapped folder
  (statically, like the rest) under its dotted name. It also reads the docstrings' ``Example:``
  heading (Google style) as griffe's ``Examples:`` section, so ``>>>`` lines render as code,
  and renders Sphinx roles (``:meth:`step```) as plain code (``step``).
* ``on_files`` (mkdocs): pages link the repository's figures as ``../results/*.png``, which is
  right on GitHub; the site gets a copy of each under ``repo/`` and those links point there.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import griffe
from mkdocs.structure.files import File, InclusionLevel

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
    "package-dir"]
LINKED = ["results/*.png"]  # repository files that the pages link as ../<path>
_EXAMPLE = re.compile(r"^(\s*)Example:$", re.MULTILINE)
_ROLE = re.compile(r":(?:attr|class|data|func|meth|mod|obj):`~?")


class PackageDirs(griffe.Extension):
    """Load the folders that ``package-dir`` maps into a package; read ``Example:`` sections."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            text = _EXAMPLE.sub(r"\1Examples:", obj.docstring.value)
            obj.docstring.value = _ROLE.sub("`", text)

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        for name, folder in sorted(PACKAGE_DIRS.items(), key=lambda item: item[0].count(".")):
            parent_name, _, leaf = name.rpartition(".")
            if parent_name.split(".")[0] != pkg.name:
                continue
            parent = pkg.modules_collection.get_member(parent_name)
            if leaf in parent.members:  # already found in the parent's folder
                continue
            module = loader._load_module(leaf, ROOT / folder / "__init__.py", parent=parent)
            parent.set_member(leaf, module)
            loader.expand_exports(module)


def on_files(files, config):
    for pattern in LINKED:
        for path in sorted(ROOT.glob(pattern)):
            rel = path.relative_to(ROOT).as_posix()
            files.append(File(f"../{rel}", src_dir=config.docs_dir, dest_dir=config.site_dir,
                              use_directory_urls=config.use_directory_urls,
                              dest_uri=f"repo/{rel}", inclusion=InclusionLevel.INCLUDED))
    return files
