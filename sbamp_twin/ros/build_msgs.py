"""Build the two ROS 2 message packages an F1/10 car needs but the package index lacks.

``ackermann_msgs`` (the ``/drive`` type) and ``tf2_msgs`` (``/tf``) are generated from
their ``.msg`` text (``ros.msg_defs``) with the Jazzy build wheels and plain CMake (no
colcon), packed as small wheels in the layout of the index's ``ros-std-msgs`` wheel
(Python modules in site-packages, libraries in ``<prefix>/lib``, ament index and CMake
config in ``<prefix>/share``), cached in the user cache directory and installed with
``pip install --no-deps``. The second call finds the cached wheels and needs no network,
no compiler and ~1 s. On the car, where ``/opt/ros/jazzy`` is sourced, the system packages
are importable and none of this runs.

Two pitfalls of the index's wheels are handled in the generated CMakeLists.txt:
their exported ``*__rosidl_generator_py`` targets name the include directories of the
machine that built them (a ``/opt/python/cp311...`` Python and its numpy), so those are
replaced by this interpreter's; and the libraries get an RPATH of ``$ORIGIN`` (and the
depth of site-packages) so they load without environment variables.
"""

from __future__ import annotations

import base64
import contextlib
import csv
import fcntl
import hashlib
import importlib
import importlib.util
import io
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy

from sbamp_twin.errors import HardwareUnavailableError
from sbamp_twin.ros.msg_defs import ACKERMANN_DRIVE, ACKERMANN_DRIVE_STAMPED, TF_MESSAGE

INSTALL_LINE = "pip install 'sbamp-twin[ros]'  (or `pip install -e '.[ros]'` in a checkout)"
BUILD_RECIPE_VERSION = "1"  # bump when the generated sources or the packing change


@dataclass(frozen=True)
class MessagePackage:
    """One ROS interface package generated from .msg text."""

    name: str
    version: str
    messages: dict[str, str]  # message name -> .msg text
    dependencies: tuple[str, ...]
    probe: str  # a message class whose import proves the package works

    @property
    def dist_name(self) -> str:
        return f"sbamp_twin_ros_{self.name}"


PACKAGES: tuple[MessagePackage, ...] = (
    MessagePackage(
        "ackermann_msgs",
        "2.0.2",
        {"AckermannDrive": ACKERMANN_DRIVE, "AckermannDriveStamped": ACKERMANN_DRIVE_STAMPED},
        ("std_msgs",),
        "AckermannDriveStamped",
    ),
    MessagePackage(
        "tf2_msgs", "0.36.14", {"TFMessage": TF_MESSAGE}, ("geometry_msgs",), "TFMessage"
    ),
)


def cache_dir() -> Path:
    """Where built wheels are kept: ``$SBAMP_TWIN_CACHE`` or the user cache directory."""
    root = os.environ.get("SBAMP_TWIN_CACHE")
    if root:
        return Path(root) / "ros-msgs"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "sbamp-twin" / "ros-msgs"


def installed(package: MessagePackage) -> bool:
    """Whether ``package`` imports with its generated type support."""
    if importlib.util.find_spec(package.name) is None:
        return False
    try:
        module = importlib.import_module(f"{package.name}.msg")
        cls = getattr(module, package.probe)
        cls.__class__._TYPE_SUPPORT  # noqa: B018 - set once the C extension loaded
        cls.__class__.__import_type_support__()
    except Exception:
        return False
    return True


def _prefix() -> Path:
    """The ROS prefix the Jazzy wheels installed into (a venv's or the interpreter's)."""
    return Path(sys.prefix)


def _rosidl_version() -> str:
    try:
        return version("ros-rosidl-generator-py")
    except PackageNotFoundError:
        return "none"


def _cache_key() -> str:
    text = "|".join(
        [
            BUILD_RECIPE_VERSION,
            sys.implementation.cache_tag,
            sysconfig.get_platform(),
            _rosidl_version(),
            *(f"{p.name}={p.version}:{sorted(p.messages.items())}" for p in PACKAGES),
        ]
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cached_wheels() -> list[Path] | None:
    """The cached wheels for this interpreter and Jazzy version, if all are there."""
    folder = cache_dir() / _cache_key()
    wheels = [next(iter(folder.glob(f"{p.dist_name}-*.whl")), None) for p in PACKAGES]
    return None if any(w is None for w in wheels) else [w for w in wheels if w is not None]


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """One builder at a time per cache (several test sessions may start together)."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def ensure_ros_messages(log: Callable[[str], None] = lambda s: None) -> None:
    """Make ``ackermann_msgs`` and ``tf2_msgs`` importable: build once, then from cache.

    Raises ``HardwareUnavailableError`` (one line, exit 2 in the CLI) when rclpy or the
    build wheels are missing, or cmake or a C/C++ compiler is not on PATH.
    """
    missing = [p for p in PACKAGES if not installed(p)]
    if not missing:
        log("ackermann_msgs and tf2_msgs are already importable")
        return
    if importlib.util.find_spec("rclpy") is None:
        raise HardwareUnavailableError(f"ROS 2 (rclpy) is not installed: {INSTALL_LINE}")
    with _locked(cache_dir()):
        wheels = cached_wheels()
        if wheels is None:
            wheels = build_wheels(cache_dir() / _cache_key(), log)
        else:
            log(f"installing cached {', '.join(w.name for w in wheels)}")
        _pip_install(wheels)
    importlib.invalidate_caches()
    still = [p.name for p in PACKAGES if not installed(p)]
    if still:
        raise HardwareUnavailableError(
            f"{', '.join(still)} installed but not importable; remove {cache_dir()} and retry"
        )


def _pip_install(wheels: list[Path]) -> None:
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--force-reinstall", "-q"]
    proc = subprocess.run([*cmd, *map(str, wheels)], capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise HardwareUnavailableError(f"pip could not install the ROS message wheels: {last}")


def check_build_tools() -> tuple[str, list[str]]:
    """cmake, a compiler and a build tool on PATH: the CMake generator and its flags."""
    if shutil.which("cmake") is None:
        raise HardwareUnavailableError(
            "cannot build ackermann_msgs/tf2_msgs: cmake not found "
            "(install it, e.g. `apt-get install cmake g++ make`)"
        )
    for tools, what in ((("c++", "g++", "clang++"), "C++"), (("cc", "gcc", "clang"), "C")):
        if not any(shutil.which(t) for t in tools):
            raise HardwareUnavailableError(
                f"cannot build ackermann_msgs/tf2_msgs: no {what} compiler found "
                "(install one, e.g. `apt-get install g++`)"
            )
    if shutil.which("ninja"):
        return "Ninja", []
    if shutil.which("make"):
        return "Unix Makefiles", []
    raise HardwareUnavailableError(
        "cannot build ackermann_msgs/tf2_msgs: neither ninja nor make found "
        "(install one, e.g. `apt-get install make`)"
    )


def _check_build_wheels() -> None:
    share = _prefix() / "share"
    for needed in ("ament_cmake", "rosidl_default_generators", "python_cmake_module"):
        if not (share / needed).is_dir():
            raise HardwareUnavailableError(
                f"the ROS 2 build wheels are missing ({needed}): {INSTALL_LINE}"
            )


_CMAKE = """\
cmake_minimum_required(VERSION 3.16)
project({name})
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
{find_deps}
# The index's wheels export *__rosidl_generator_py targets with the include directories of
# the machine that built them; point them at this interpreter's Python and numpy.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _imported)
  if(_t MATCHES "__rosidl_generator_py$")
    set_target_properties(${{_t}} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "{py_includes}")
  endif()
endforeach()
rosidl_generate_interfaces(${{PROJECT_NAME}}
  {msg_files}
  DEPENDENCIES {deps})
ament_export_dependencies(rosidl_default_runtime)
ament_package()
"""

_PACKAGE_XML = """\
<?xml version="1.0"?>
<package format="3">
  <name>{name}</name>
  <version>{version}</version>
  <description>{name} generated by sbamp-twin from the public .msg definitions.</description>
  <maintainer email="sbamp-twin@example.invalid">sbamp-twin</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
{deps}
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
"""


def write_sources(package: MessagePackage, folder: Path) -> None:
    """The package's CMakeLists.txt, package.xml and msg/*.msg under ``folder``."""

    (folder / "msg").mkdir(parents=True, exist_ok=True)
    for msg_name, text in package.messages.items():
        (folder / "msg" / f"{msg_name}.msg").write_text(text)
    py_includes = ";".join([sysconfig.get_paths()["include"], numpy.get_include()])
    (folder / "CMakeLists.txt").write_text(
        _CMAKE.format(
            name=package.name,
            find_deps="\n".join(f"find_package({d} REQUIRED)" for d in package.dependencies),
            py_includes=py_includes,
            msg_files="\n  ".join(f'"msg/{m}.msg"' for m in package.messages),
            deps=" ".join(package.dependencies),
        )
    )
    deps = "\n".join(f"  <depend>{d}</depend>" for d in package.dependencies)
    (folder / "package.xml").write_text(
        _PACKAGE_XML.format(name=package.name, version=package.version, deps=deps)
    )


def build_wheels(out_dir: Path, log: Callable[[str], None] = lambda s: None) -> list[Path]:
    """Generate, compile and pack every package into a wheel in ``out_dir``."""
    generator, _ = check_build_tools()
    _check_build_wheels()
    out_dir.mkdir(parents=True, exist_ok=True)
    site_rel = Path(sysconfig.get_path("platlib")).relative_to(_prefix())
    wheels = []
    with tempfile.TemporaryDirectory(prefix="sbamp-ros-msgs-") as tmp:
        for package in PACKAGES:
            log(f"building {package.name} (one-off, ~20 s)")
            src, build, stage = (Path(tmp) / package.name / d for d in ("src", "build", "stage"))
            write_sources(package, src)
            depth = "/".join([".."] * len(site_rel.parts))  # site-packages/<pkg>/ -> lib/
            rpath = f"$ORIGIN;$ORIGIN/{depth}"
            configure = [
                "cmake", "-S", str(src), "-B", str(build), "-G", generator,
                f"-DCMAKE_PREFIX_PATH={_prefix()}",
                f"-DCMAKE_INSTALL_PREFIX={stage}",
                f"-DPython3_EXECUTABLE={sys.executable}",
                "-DBUILD_TESTING=OFF",
                "-DCMAKE_BUILD_TYPE=Release",
                f"-DCMAKE_INSTALL_RPATH={rpath}",
            ]  # fmt: skip
            _run(configure, package.name)
            _run(["cmake", "--build", str(build), "-j", str(os.cpu_count() or 2)], package.name)
            _run(["cmake", "--install", str(build)], package.name)
            wheels.append(pack_wheel(package, stage, site_rel, out_dir))
    return wheels


def _run(cmd: list[str], what: str) -> None:
    env = {**os.environ, "AMENT_PREFIX_PATH": str(_prefix())}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        lines = (proc.stdout + proc.stderr).strip().splitlines()
        errors = [ln for ln in lines if "error" in ln.lower()] or lines or ["(no output)"]
        raise HardwareUnavailableError(f"building {what} failed: {errors[0].strip()}")


def _record_line(arcname: str, data: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return [arcname, f"sha256={digest}", str(len(data))]


def pack_wheel(package: MessagePackage, stage: Path, site_rel: Path, out_dir: Path) -> Path:
    """The staged install tree as a wheel: site-packages at the root, the rest as data."""
    tag = f"cp{sys.version_info.major}{sys.version_info.minor}"
    plat = sysconfig.get_platform().replace("-", "_").replace(".", "_")
    dist, version = package.dist_name, package.version
    path = out_dir / f"{dist}-{version}-{tag}-{tag}-{plat}.whl"
    info = f"{dist}-{version}.dist-info"
    records: list[list[str]] = []
    tmp_path = path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as zf:

        def add(arcname: str, data: bytes, mode: int = 0o644) -> None:
            zi = zipfile.ZipInfo(arcname, date_time=(2026, 1, 1, 0, 0, 0))
            zi.external_attr = (mode & 0xFFFF) << 16
            zi.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(zi, data)
            records.append(_record_line(arcname, data))

        files = (p for p in stage.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
        for file in sorted(files):
            rel = file.relative_to(stage)
            if rel.parts[: len(site_rel.parts)] == site_rel.parts:
                arcname = Path(*rel.parts[len(site_rel.parts) :]).as_posix()
            else:
                arcname = f"{dist}-{version}.data/data/{rel.as_posix()}"
            add(arcname, file.read_bytes(), file.stat().st_mode)
        add(
            f"{info}/METADATA",
            (
                f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n"
                f"Summary: ROS 2 Jazzy {package.name}, built by sbamp-twin from .msg text\n"
            ).encode(),
        )
        add(
            f"{info}/WHEEL",
            (
                f"Wheel-Version: 1.0\nGenerator: sbamp-twin\nRoot-Is-Purelib: false\n"
                f"Tag: {tag}-{tag}-{plat}\n"
            ).encode(),
        )
        add(f"{info}/top_level.txt", f"{package.name}\n".encode())
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerows(records)
        writer.writerow([f"{info}/RECORD", "", ""])
        zf.writestr(f"{info}/RECORD", buf.getvalue())
    tmp_path.replace(path)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m sbamp_twin.ros.build_msgs``: build (once) and install the packages."""
    ensure_ros_messages(log=lambda s: print(s, file=sys.stderr))
    print("ackermann_msgs and tf2_msgs are installed", file=sys.stderr)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except HardwareUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
