"""Build hook: install the query page's browser assets (YASGUI) from the npm registry.

``web/package.json`` pins ``@zazuko/yasgui`` and ``web/package-lock.json`` locks its tree;
this hook runs ``npm ci`` there and copies YASGUI's prebuilt bundle (``build/yasgui.min.js``
and ``.css``, the package's own build output) into ``gmark_rdf/service/static/vendor/``, where
``gmark serve`` serves it. The copy is not committed (``.gitignore``); the wheel takes it as a
build artifact and an editable install serves it from the source tree. A stamp (the lock
file's sha256) skips ``npm ci`` when the copy is already there for the same lock, so a
re-install is not slowed down; a missing npm is an error that says what to install.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

try:
    from hatchling.builders.hooks.plugin.interface import BuildHookInterface
except ImportError:  # imported without hatchling (tests/test_packaging.py): the functions only
    BuildHookInterface = object

VENDOR = Path("gmark_rdf/service/static/vendor")
BUNDLE = {"yasgui.min.js": "build/yasgui.min.js", "yasgui.min.css": "build/yasgui.min.css"}
PACKAGE = "@zazuko/yasgui"
STAMP = ".lock-sha256"


class WebAssetsError(RuntimeError):
    """The browser assets could not be installed (npm missing or failing)."""


def lock_digest(web: Path) -> str:
    return hashlib.sha256((web / "package-lock.json").read_bytes()).hexdigest()


def assets_current(root: Path) -> bool:
    """Whether the vendored copy exists and was made from the current lock file."""
    vendor = root / VENDOR
    stamp = vendor / STAMP
    return (all((vendor / name).is_file() for name in BUNDLE) and stamp.is_file()
            and stamp.read_text().strip() == lock_digest(root / "web"))


def build_web_assets(root: Path, npm: str | None = None) -> bool:
    """Install and copy the assets unless current; True when ``npm ci`` ran."""
    web = root / "web"
    if not (web / "package-lock.json").is_file():
        raise WebAssetsError(f"{web / 'package-lock.json'} is missing: the web assets cannot "
                             "be installed reproducibly (restore it from git)")
    if assets_current(root):
        return False
    npm = npm or shutil.which("npm")
    if npm is None:
        raise WebAssetsError(
            "gmark-rdf's build needs npm (Node.js >= 18) to install the SPARQL query page's "
            f"YASGUI ({PACKAGE}, locked in web/package-lock.json) from the npm registry, and "
            "no `npm` is on PATH: install Node.js and npm (Debian: apt-get install -y nodejs "
            "npm), then re-run the install")
    done = subprocess.run([npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts"], cwd=web,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-15:])
        raise WebAssetsError(f"`npm ci` in {web} failed (exit {done.returncode}); it installs "
                             f"{PACKAGE} from the npm registry:\n{tail}")
    source = web / "node_modules" / PACKAGE
    vendor = root / VENDOR
    vendor.mkdir(parents=True, exist_ok=True)
    for name, rel in BUNDLE.items():
        shutil.copyfile(source / rel, vendor / name)
    meta = json.loads((source / "package.json").read_text(encoding="utf-8"))
    (vendor / "NOTICE.txt").write_text(
        f"{meta['name']} {meta['version']} ({meta.get('license', 'see package')} licence), "
        f"installed by `npm ci` from web/package-lock.json; files {', '.join(BUNDLE.values())} "
        "of the npm package, unchanged.\n", encoding="utf-8")
    (vendor / STAMP).write_text(lock_digest(web) + "\n")
    return True


class WebAssetsHook(BuildHookInterface):  # type: ignore[misc]
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        root = Path(self.root)
        build_web_assets(root)
        if version != "editable":  # an editable install serves them from the source tree
            build_data["artifacts"].extend(
                f"/{VENDOR.as_posix()}/{name}" for name in (*BUNDLE, "NOTICE.txt"))
