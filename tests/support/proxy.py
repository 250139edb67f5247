"""Several study processes behind Debian's nginx on localhost, as the scale-out test and the
HTTP benchmark run them: the repository's own proxy configuration (deploy/nginx-scale.conf)
with only its upstream servers and listen line replaced, nginx a non-daemon child process whose
configuration, pid, logs and temporary files live in a temporary folder.
"""

from __future__ import annotations

import grp
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from app.core.resources import NGINX_CONFIG
from app.simulate.server import STOP_TIMEOUT_S, ServerProcess, free_port

NGINX_CANDIDATES = ("/usr/sbin/nginx", "/usr/local/sbin/nginx")
START_TIMEOUT_S = 15.0
UPSTREAM_BLOCK = re.compile(r"(upstream\s+study_app\s*\{)(.*?)(\})", re.S)
UPSTREAM_SERVER = re.compile(r"^[ \t]*server[ \t]+\S+([^;\n]*);[^\n]*\n", re.M)
LISTEN = re.compile(r"^([ \t]*)listen[ \t]+8080;", re.M)


class ProxyUnavailable(RuntimeError):
    """nginx is not installed, or the configuration does not say what it must."""


def nginx_binary() -> str | None:
    """Debian's nginx, if installed."""
    found = shutil.which("nginx")
    if found:
        return found
    return next((path for path in NGINX_CANDIDATES if os.access(path, os.X_OK)), None)


def render_site(backends: Sequence[str], port: int, source: Path = NGINX_CONFIG) -> str:
    """deploy/nginx-scale.conf for these backends ("127.0.0.1:8001") on 127.0.0.1:`port`."""
    text = source.read_text(encoding="utf-8")
    block = UPSTREAM_BLOCK.search(text)
    if block is None or not UPSTREAM_SERVER.search(block.group(2)):
        raise ProxyUnavailable(f"{source} has no `upstream study_app` block with server lines")
    if not LISTEN.search(text):
        raise ProxyUnavailable(f"{source} has no `listen 8080;` line")
    first = UPSTREAM_SERVER.search(block.group(2))
    assert first is not None
    # The first server line becomes one per backend (with its parameters), the others go.
    servers = "".join(f"    server {backend}{first.group(1)};\n" for backend in backends)
    lines = iter([servers])
    body = UPSTREAM_SERVER.sub(lambda _m: next(lines, ""), block.group(2))
    text = text[: block.start(2)] + body + text[block.end(2) :]
    return LISTEN.sub(lambda m: f"{m.group(1)}listen 127.0.0.1:{port};", text)


def _worker_user() -> str:
    """As root, nginx's workers need a user whose group exists (Debian has no group nobody)."""
    if os.geteuid() != 0:
        return ""
    for group in ("nogroup", "nobody"):
        try:
            grp.getgrnam(group)
        except KeyError:
            continue
        return f"user nobody {group};\n"
    return "user root;\n"


def main_config(folder: Path, site: Path, *, workers: int) -> str:
    """nginx.conf around the site: everything of nginx's own in `folder`."""
    temp = "\n".join(
        f"    {kind}_temp_path {folder / kind};"
        for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    return (
        f"{_worker_user()}"
        f"worker_processes {workers};\n"
        f"pid {folder / 'nginx.pid'};\n"
        f"error_log {folder / 'error.log'} warn;\n"
        "events {\n    worker_connections 4096;\n}\n"
        "http {\n"
        f"{temp}\n"
        "    access_log off;\n"
        f"    include {site};\n"
        "}\n"
    )


class NginxProcess:
    """nginx in front of `backends` on a free port of 127.0.0.1 (`start`, `stop`)."""

    def __init__(
        self,
        backends: Sequence[str],
        *,
        port: int | None = None,
        workers: int = 1,
        log_path: Path | None = None,
    ) -> None:
        binary = nginx_binary()
        if binary is None:
            raise ProxyUnavailable("nginx is not installed (Debian: apt-get install nginx)")
        self.binary = binary
        self.backends = list(backends)
        self.port = port or free_port()
        self.workers = workers
        self.log_path = log_path
        self.folder: Path | None = None
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        """Write the configuration, start nginx and wait until it accepts connections."""
        self.folder = Path(tempfile.mkdtemp(prefix="study-nginx-"))
        self.folder.chmod(0o755)  # the workers (not root) reach their temporary folders
        site = self.folder / "study.conf"
        site.write_text(render_site(self.backends, self.port), encoding="utf-8")
        config = self.folder / "nginx.conf"
        config.write_text(main_config(self.folder, site, workers=self.workers), encoding="utf-8")
        command = [self.binary, "-p", str(self.folder), "-c", str(config), "-e", "stderr"]
        self.process = subprocess.Popen(
            [*command, "-g", "daemon off;"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self._accepts():
            if self.process.poll() is not None:
                _, errors = self.process.communicate()
                raise ProxyUnavailable(
                    f"nginx exited with {self.process.returncode}: "
                    + errors.decode(errors="replace").strip()[-2000:]
                )
            if time.monotonic() > deadline:
                self.stop()
                raise ProxyUnavailable(f"nginx did not listen within {START_TIMEOUT_S:.0f} s")
            time.sleep(0.05)

    def _accepts(self) -> bool:
        try:
            with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                return True
        except OSError:
            return False

    def error_log(self) -> str:
        """What nginx logged (warnings and errors) so far."""
        if self.folder is None or not (self.folder / "error.log").exists():
            return ""
        return (self.folder / "error.log").read_text(encoding="utf-8", errors="replace")

    def stop(self) -> None:
        """SIGQUIT (a graceful stop; SIGKILL if it hangs), then remove the folder."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGQUIT)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=STOP_TIMEOUT_S)
        if self.process is not None and self.process.stderr is not None:
            self.process.stderr.close()
        if self.folder is not None:
            if self.log_path is not None:
                self.log_path.write_text(self.error_log(), encoding="utf-8")
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None

    def __enter__(self) -> NginxProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ScaledOut:
    """`n` study processes (STUDY_PROCESS_NAME app-1 ... app-n) on one database, behind nginx.

    The processes start at once (they migrate one after the other under the migration lock).
    """

    def __init__(
        self,
        env: Mapping[str, str],
        n: int = 2,
        *,
        log_dir: Path | None = None,
        log_prefix: str = "scale",
        nginx_workers: int = 1,
    ) -> None:
        if n < 1:
            raise ValueError("n must be at least 1")
        self.servers = [
            ServerProcess(
                # nginx on this machine: its X-Forwarded-For is believed (as the recipe says)
                {**env, "STUDY_PROCESS_NAME": f"app-{i}", "STUDY_TRUSTED_PROXIES": "127.0.0.1"},
                log_path=log_dir / f"{log_prefix}-app-{i}.log" if log_dir else None,
            )
            for i in range(1, n + 1)
        ]
        self.proxy = NginxProcess(
            [f"127.0.0.1:{server.port}" for server in self.servers],
            workers=nginx_workers,
            log_path=log_dir / f"{log_prefix}-nginx.log" if log_dir else None,
        )

    @property
    def base_url(self) -> str:
        return self.proxy.base_url

    @property
    def names(self) -> list[str]:
        return [server.env["STUDY_PROCESS_NAME"] for server in self.servers]

    def start(self) -> None:
        failures: list[BaseException] = []

        def start(server: ServerProcess) -> None:
            try:
                server.start()
            except BaseException as exc:  # noqa: BLE001 (raised below, after the others)
                failures.append(exc)

        threads = [threading.Thread(target=start, args=(s,)) for s in self.servers]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        if failures:
            self.stop()
            raise failures[0]
        try:
            self.proxy.start()
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        self.proxy.stop()
        for server in self.servers:
            server.stop()

    def __enter__(self) -> ScaledOut:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
