"""Where the files the app reads at run time are: package data of the installed ``app`` package.

The repository keeps static/, migrations/, studies/ and deploy/ at its top; pyproject.toml maps
them into the wheel as ``app/static``, ``app/migrations``, ``app/studies`` and ``app/deploy``.
An editable checkout has no such folders inside ``app/``, so they are read beside the package
there: the same names in both cases, and nothing depends on the working directory.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def _package_folder(package: str) -> Path:
    """The folder of an installed package on disk (the server hands plain paths to Starlette,
    Jinja2 and Alembic, so a zipped install is refused)."""
    found = importlib.resources.files(package)
    if not isinstance(found, Path):
        raise RuntimeError(f"the {package} package must be installed as files, not in an archive")
    return found


APP_DIR = _package_folder("app")


def _data_folder(name: str) -> Path:
    """One of the top-level folders the wheel carries: inside the package when installed, beside
    it in the checkout (the folder of pyproject.toml)."""
    installed, checkout = APP_DIR / name, APP_DIR.parent / name
    if installed.is_dir():
        return installed
    if checkout.is_dir() and (APP_DIR.parent / "pyproject.toml").is_file():
        return checkout
    raise RuntimeError(f"the app's {name}/ folder is missing from {APP_DIR} (a broken install)")


STATIC_DIR = _data_folder("static")  # the pages' scripts, styles and static HTML
MIGRATIONS_DIR = _data_folder("migrations")  # Alembic's script location
STUDIES_DIR = _data_folder("studies")  # the example studies a power simulation may run on
NGINX_CONFIG = _data_folder("deploy") / "nginx-scale.conf"  # the scale-out proxy's configuration
TEMPLATE_DIR = APP_DIR / "templates"  # the Jinja2 pages
DEFAULT_DEFINITION_PATH = APP_DIR / "study" / "default.toml"  # the study served when none is set
