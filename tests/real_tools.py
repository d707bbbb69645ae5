"""The real Label Studio and CVAT's dataset framework (datumaro) for the interop tests, each in its own virtual
environment: their dependency trees are big and pinned (Label Studio pins Django, numpy and ~150 more), so they stay
out of the toolkit's; and the npm packages of the glTF tests (``tests/js``: the Khronos validator, three.js).

The tests build what they need on first use (``ensure_tool``, ``ensure_npm_packages``: once per machine, under a file
lock, so pytest-xdist's workers never build the same thing twice or use it half-built), so the README's two commands
are all a fresh machine needs. Standard library only, so that ``.ci/run`` can build the venvs ahead, while the toolkit
installs:

    python3.11 tests/real_tools.py build                  # both, at the repository root (idempotent)
    python3.11 tests/real_tools.py build label-studio     # or one of them

``.venv-label-studio/`` gets ``label-studio`` and a migrated data folder with the local test user
(``test-data-template/``: a test copies it, so its server starts in seconds instead of the minutes Django's migrations
take); ``.venv-datumaro/`` gets ``datumaro``. ``AMATEUR_DRAWINGS_LABEL_STUDIO_VENV`` and
``AMATEUR_DRAWINGS_DATUMARO_VENV`` point the tests at venvs elsewhere. The server listens on 127.0.0.1 only, with
its version check, analytics and error reporting off: it reaches nothing outside this machine.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Callable, Iterator, TypeVar

REPO = Path(__file__).resolve().parents[1]
#: tool -> (pip requirement, venv folder at the repository root, environment variable that overrides it)
TOOLS = {
    "label-studio": ("label-studio==1.23.2", ".venv-label-studio", "AMATEUR_DRAWINGS_LABEL_STUDIO_VENV"),
    "datumaro": ("datumaro==1.13.12", ".venv-datumaro", "AMATEUR_DRAWINGS_DATUMARO_VENV"),
}
#: The local test user of the test server (created in the template; nothing outside 127.0.0.1 can reach it).
USERNAME, PASSWORD, TOKEN = "tester@example.com", "local-test-password", "a1b2c3d4e5f60718293a4b5c6d7e8f9012345678"
TEMPLATE = "test-data-template"
BUILT = ".built"  # in a venv: the requirement it was built with
JS = REPO / "tests" / "js"  # package.json + package-lock.json of the glTF tests' npm packages
Built = TypeVar("Built")


def venv_path(tool: str) -> Path:
    requirement, folder, variable = TOOLS[tool]
    return Path(os.environ.get(variable) or REPO / folder)


def built_venv(tool: str) -> Path | None:
    """The tool's venv when it is built with the pinned requirement, else None."""
    venv = venv_path(tool)
    marker = venv / BUILT
    return venv if marker.is_file() and marker.read_text().strip() == TOOLS[tool][0] else None


@contextlib.contextmanager
def _exclusive(lock: Path) -> Iterator[None]:
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)  # released when the file closes, also when the process dies
        yield


def build_once(lock: Path, is_built: Callable[[], Built | None], build: Callable[[], None]) -> Built:
    """``is_built()``'s answer, after ``build()`` when it had none. Checked and built under an exclusive lock on
    ``lock``, so that of several processes asking at once one builds and the others wait and use what it built
    (never half of it); a build that dies leaves no answer, and the next caller builds again."""
    with _exclusive(lock):
        found = is_built()
        if found is None:
            build()
            found = is_built()
    if found is None:
        raise RuntimeError(f"built, but still not found (lock {lock})")
    return found


def ensure_tool(tool: str) -> Path:
    """The tool's venv, built first if it is not (Label Studio: ~14 min on a busy 2-core machine, see
    docs/editor.md)."""
    venv = venv_path(tool)
    return build_once(venv.with_name(venv.name + ".lock"), lambda: built_venv(tool), lambda: build([tool]))


def npm_packages() -> Path | None:
    """``tests/js/node_modules`` when every package of ``package-lock.json`` is installed at its locked version."""
    locked = json.loads((JS / "package-lock.json").read_text(encoding="utf-8"))["packages"]
    for where, entry in locked.items():
        manifest = JS / where / "package.json"
        if where and (not manifest.is_file()
                      or json.loads(manifest.read_text(encoding="utf-8")).get("version") != entry["version"]):
            return None
    return JS / "node_modules"


def install_npm_packages() -> None:
    if shutil.which("node") is None or shutil.which("npm") is None:
        raise RuntimeError("the glTF tests need node and npm: apt-get install -y nodejs npm (.ci/run does)")
    print(f"npm ci in {JS} ...", flush=True)
    subprocess.run(["npm", "ci", "--no-audit", "--no-fund", "--silent"], cwd=JS, check=True, timeout=1200)


def ensure_npm_packages() -> Path:
    """``tests/js/node_modules``, installed first (``npm ci``, pinned by package-lock.json) if it is not."""
    return build_once(JS / ".npm-ci.lock", npm_packages, install_npm_packages)


def server_environment(data_dir: Path, document_root: Path | None = None) -> dict[str, str]:
    """Label Studio's settings for a local test server: its data folder, local files served from
    ``document_root``, and nothing sent anywhere (no version check, analytics or Sentry)."""
    env = {**os.environ, "LABEL_STUDIO_BASE_DATA_DIR": str(data_dir), "LATEST_VERSION_CHECK": "false",
           "COLLECT_ANALYTICS": "false", "SENTRY_DSN": "", "FRONTEND_SENTRY_DSN": "",
           "LABEL_STUDIO_DISABLE_SIGNUP_WITHOUT_LINK": "true"}
    if document_root is not None:
        env.update(LOCAL_FILES_SERVING_ENABLED="true", LOCAL_FILES_DOCUMENT_ROOT=str(document_root))
    return env


def _user_arguments() -> list[str]:
    return ["--username", USERNAME, "--password", PASSWORD, "--user-token", TOKEN, "--enable-legacy-api-token"]


def init_data_dir(venv: Path, data_dir: Path) -> None:
    """Django's migrations and the test user, in ``data_dir`` (minutes on a busy 2-core machine)."""
    subprocess.run([str(venv / "bin" / "label-studio"), "init", "--no-browser", "--data-dir", str(data_dir),
                    *_user_arguments()], env=server_environment(data_dir), check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.STDOUT, timeout=1200)


def build(tools: list[str]) -> None:
    for tool in tools:
        requirement = TOOLS[tool][0]
        venv = venv_path(tool)
        if built_venv(tool):
            print(f"{tool}: {venv} is built ({requirement})")
            continue
        began = time.monotonic()
        if not (venv / "bin" / "python").exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", requirement], check=True)
        if tool == "label-studio":
            shutil.rmtree(venv / TEMPLATE, ignore_errors=True)
            init_data_dir(venv, venv / TEMPLATE)
        (venv / BUILT).write_text(requirement + "\n")
        print(f"{tool}: built {venv} ({requirement}) in {time.monotonic() - began:.0f} s")


class LabelStudio:
    """The REST API of a running server, as the test user (``Authorization: Token ...``)."""

    def __init__(self, url: str):
        self.url = url

    def call(self, method: str, path: str, body: object = None, timeout_s: float = 300) -> bytes:
        data = None if body is None else json.dumps(body).encode("utf-8")
        request = urllib.request.Request(self.url + path, data=data, method=method,
                                         headers={"Authorization": f"Token {TOKEN}",
                                                  "Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=timeout_s) as response:
                return response.read()
        except urllib.error.HTTPError as error:
            raise RuntimeError(f"Label Studio: {method} {path}: HTTP {error.code}: {error.read()[:600]!r}") from None

    def json(self, method: str, path: str, body: object = None):
        return json.loads(self.call(method, path, body))


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def label_studio_server(venv: Path, work: Path, document_root: Path, start_timeout_s: float = 900
                        ) -> Iterator[LabelStudio]:
    """A Label Studio server on 127.0.0.1 with its own data folder in ``work`` (a copy of the venv's template,
    else migrated here), serving local files from ``document_root``; stopped (its whole process group) on exit."""
    data_dir = work / "label-studio-data"
    if (venv / TEMPLATE).is_dir():
        shutil.copytree(venv / TEMPLATE, data_dir)
    else:
        init_data_dir(venv, data_dir)
    port = _free_port()
    log = open(work / "label-studio.log", "wb")
    process = subprocess.Popen(
        [str(venv / "bin" / "label-studio"), "start", "--no-browser", "--internal-host", "127.0.0.1", "--port",
         str(port), "--data-dir", str(data_dir), *_user_arguments()],
        env=server_environment(data_dir, document_root), stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True)
    server = LabelStudio(f"http://127.0.0.1:{port}")
    try:
        deadline = time.monotonic() + start_timeout_s
        while True:
            if process.poll() is not None:
                raise RuntimeError(f"label-studio exited with {process.returncode}: "
                                   f"{(work / 'label-studio.log').read_bytes()[-2000:]!r}")
            try:
                if server.call("GET", "/health", timeout_s=5):
                    break
            except (OSError, RuntimeError):
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"label-studio did not answer on port {port} within {start_timeout_s:.0f} s")
            time.sleep(1)
        yield server
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        log.close()


def run_in_venv(venv: Path, script: Path, *arguments: str, timeout_s: float = 600) -> None:
    """``script`` under the venv's own Python (the tool's side of a test: it imports only that tool)."""
    completed = subprocess.run([str(venv / "bin" / "python"), str(script), *arguments], capture_output=True,
                               text=True, timeout=timeout_s, env={**os.environ, "PYTHONPATH": ""})
    if completed.returncode:
        raise RuntimeError(f"{script.name} {' '.join(arguments)}: exit {completed.returncode}\n"
                           f"{completed.stderr[-3000:]}")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] != "build" or not set(sys.argv[2:]) <= set(TOOLS):
        sys.exit(f"usage: {sys.argv[0]} build [{'|'.join(TOOLS)} ...]")
    for name in sys.argv[2:] or list(TOOLS):
        print(f"{name}: {ensure_tool(name)} holds {TOOLS[name][0]}")
