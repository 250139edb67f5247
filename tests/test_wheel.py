"""The package installs as a wheel and runs from anywhere: everything the app reads at run time
is package data (app/core/resources.py), none of it read from the checkout.

The slow test builds the wheel offline (no build isolation, no index), installs it alone into a
fresh venv outside the checkout and serves a study from an empty folder. The venv borrows the
project's installed dependencies through a .pth file listing the dev venv's site-packages (and
cmeel's prefix, which pinocchio's own .pth adds), so the editable install's finder, which only
runs from a .pth in a site folder, stays out of sight.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import tomllib
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from app.core.migrate import is_at_head
from app.simulate.server import free_port
from app.study.runtime import StudyRuntime
from tests.support.paths import SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

ROOT = Path(__file__).resolve().parents[1]
BUILD_CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
# What the wheel is built from: the project's metadata and its packages' folders.
SOURCES = ("pyproject.toml", "README.md", "app", "planners", *BUILD_CONFIG["package-dir"].values())
# Where cmeel's packages (pinocchio) are, beside site-packages, as cmeel's own .pth finds them.
CMEEL_SITELIB = Path("cmeel.prefix") / Path(sysconfig.get_path("purelib")).relative_to(sys.prefix)
START_TIMEOUT_S = 180.0  # a bound for a broken server, not a speed goal: it waits for /healthz
STOP_TIMEOUT_S = 30.0
IGNORED = shutil.ignore_patterns("__pycache__")
# The facts the installed package reports about itself, from a folder outside the checkout.
INSTALLED_FACTS = """
import json, app, planners
from app.core import resources
from app.experimenter.power.studies import study_files
from app.study.definition_loader import load_definition
from planners import available_layouts
print(json.dumps({
    "app": app.__file__, "planners": planners.__file__,
    "resources": [str(p) for p in (resources.STATIC_DIR, resources.MIGRATIONS_DIR,
                  resources.STUDIES_DIR, resources.NGINX_CONFIG, resources.TEMPLATE_DIR,
                  resources.DEFAULT_DEFINITION_PATH)],
    "default_study": load_definition().name,
    "studies": sorted(study_files(resources.DEFAULT_DEFINITION_PATH)),
    "layouts": list(available_layouts()),
}))
"""


def _package_folders() -> dict[str, Path]:
    """Every package and data folder of the tree, by the dotted name the wheel gives it."""
    roots = {"app": ROOT / "app", "planners": ROOT / "planners"}
    roots |= {name: ROOT / folder for name, folder in BUILD_CONFIG["package-dir"].items()}
    found: dict[str, Path] = {}
    for name, root in roots.items():
        for folder in (root, *sorted(p for p in root.rglob("*") if p.is_dir())):
            parts = folder.relative_to(root).parts
            if "__pycache__" in parts or not any(f.is_file() for f in folder.iterdir()):
                continue
            dotted = ".".join((name, *parts))
            if dotted not in roots or folder == root:
                found[dotted] = folder
    return found


def test_the_build_lists_every_package_and_data_folder() -> None:
    listed, found = set(BUILD_CONFIG["packages"]), set(_package_folders())
    assert listed == found, f"pyproject.toml packages: add {found - listed}, drop {listed - found}"


def test_every_data_file_matches_a_package_data_pattern() -> None:
    patterns = BUILD_CONFIG["package-data"]
    missed = [
        str(path.relative_to(ROOT))
        for package, folder in _package_folders().items()
        for path in folder.iterdir()
        if path.is_file()
        and path.suffix not in (".py", ".pyc")
        and not any(
            fnmatch.fnmatch(path.name, pattern)
            for pattern in (*patterns["*"], *patterns.get(package, ()))
        )
    ]
    assert not missed, "add their pattern to [tool.setuptools.package-data] in pyproject.toml"


def _run(*command: str | Path, cwd: Path, env: dict[str, str] | None = None) -> str:
    done = subprocess.run(
        [str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, f"{command}\n{done.stdout}\n{done.stderr}"
    return done.stdout


def _clean_env(**extra: str) -> dict[str, str]:
    """This process's environment without Python's search-path settings or STUDY_ settings."""
    kept = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith(("PYTHON", "STUDY_", "VIRTUAL_ENV"))
    }
    return {**kept, "PYTHONNOUSERSITE": "1", **extra}


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The python of a fresh venv holding only the wheel (plus the dev venv's dependencies)."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"  # a copy: the build's own build/ and egg-info stay out of the checkout
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, ignore=IGNORED)
        else:
            source.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    pip = (sys.executable, "-m", "pip", "--disable-pip-version-check")
    _run(*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", work / "dist",
         source, cwd=work)  # fmt: skip
    (wheel,) = (work / "dist").glob("*.whl")
    _run(sys.executable, "-m", "venv", "--without-pip", work / "venv", cwd=work)
    python = work / "venv" / "bin" / "python"
    _run(*pip, "--python", python, "install", "--no-deps", "--no-index", wheel, cwd=work)
    site = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))",
                     cwd=work).strip())  # fmt: skip
    dependencies = Path(sysconfig.get_path("purelib"))
    (site / "dev-dependencies.pth").write_text(f"{dependencies}\n{dependencies / CMEEL_SITELIB}\n")
    return python


@pytest.mark.slow
def test_the_installed_package_reads_only_its_own_files(installed: Path, tmp_path: Path) -> None:
    facts = json.loads(_run(installed, "-c", INSTALLED_FACTS, cwd=tmp_path, env=_clean_env()))
    venv = installed.parents[1]
    for path in (facts["app"], facts["planners"], *facts["resources"]):
        assert Path(path).is_relative_to(venv), path
        assert Path(path).exists(), path
    assert facts["default_study"]
    assert {"studies/kitchen.toml", "studies/equal-exposure.toml"} <= set(facts["studies"])
    assert {"uncluttered-row", "cluttered-tools"} <= set(facts["layouts"])


@pytest.fixture
def served(
    installed: Path,
    tmp_path: Path,
    cache_dir: Path,
    study_runtimes: Callable[[Path], StudyRuntime],
) -> Iterator[str]:
    """`python -m app serve` of the installed package, from an empty folder, on a new database."""
    study_runtimes(SMALL_STUDY)  # planned once per run: the server reads its motions
    port = free_port()
    env = _clean_env(
        STUDY_DATABASE_URL=f"sqlite:///{tmp_path / 'study.db'}",
        STUDY_DEFINITION=str(SMALL_STUDY),
        STUDY_CACHE_DIR=str(cache_dir),
        STUDY_ADMIN_PASSWORD=ADMIN_PASSWORD,
        STUDY_ENROL_RATE_PER_MINUTE="0",
        STUDY_HOST="127.0.0.1",
        STUDY_PORT=str(port),
    )
    log = tmp_path / "server.log"
    with log.open("wb") as output:
        process = subprocess.Popen(
            [str(installed), "-m", "app", "serve"],
            cwd=tmp_path,
            env=env,
            stdout=output,
            stderr=subprocess.STDOUT,
        )
    base_url = f"http://127.0.0.1:{port}"
    try:
        _wait_until_healthy(process, base_url, log)
        yield base_url
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _wait_until_healthy(process: subprocess.Popen[bytes], base_url: str, log: Path) -> None:
    """Until /healthz answers 200; fails with the log when the server exits first."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"the server exited ({process.returncode}):\n{log.read_text()}")
        try:
            with urllib.request.urlopen(f"{base_url}/healthz", timeout=2) as answer:
                if answer.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            pass
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=0.5)  # between tries, unless the server exits
    pytest.fail(f"the server did not answer /healthz:\n{log.read_text()}")


@pytest.mark.slow
def test_the_installed_wheel_serves_a_study_from_another_folder(
    served: str, tmp_path: Path
) -> None:
    database_url = f"sqlite:///{tmp_path / 'study.db'}"
    assert is_at_head(database_url)  # the server migrated the new database on start
    with httpx.Client(base_url=served, timeout=60) as http:
        started = http.post("/start?PROLIFIC_PID=wheel-test", follow_redirects=False)
        assert started.status_code == 303, started.text
        page = http.get(started.headers["location"])
        assert page.status_code == 200 and "/static/study.js" in page.text
        for asset in ("/static/study.js", "/static/style.css", "/static/docs/swagger-init.js"):
            assert http.get(asset).status_code == 200, asset
        token = started.headers["location"].rsplit("/", 1)[1]
        viewer = http.get(f"/viewer/{token}")
        assert viewer.status_code == 200
        assets = set(re.findall(r"/viewer/assets/[\w.-]+", viewer.text))
        assert assets, "the 3D view's page names no assets"
        for asset in assets:
            answer = http.get(asset)
            assert answer.status_code == 200 and answer.content, asset
        sign_in = http.get("/admin/login")
        assert sign_in.status_code == 200 and 'type="password"' in sign_in.text
