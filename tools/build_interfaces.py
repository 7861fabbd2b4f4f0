"""
Build the interface packages of interfaces/ into the PyPI-route environment (.venv).

tf2_msgs and ackermann_msgs have no PyPI wheel. ``./robodyn setup`` runs this script with the
environment's Python: each package under ``interfaces/`` that cannot be imported is generated
with the rosidl generators of the PyPI Jazzy wheels (CMake, a C/C++ compiler and the Python
headers of this machine) and installed into the environment's prefix, which is already an
ament prefix, so nothing is needed at run time.

A package is skipped when the environment imports it from elsewhere (a ROS install), or when
our own build of the same definitions is installed already (a digest in
``<prefix>/share/<package>/robodyn-interface.sha256``). Without the tools it prints one line
naming what is missing and exits 3: everything else works, /tf and Ackermann input are off.

    python tools/build_interfaces.py [--prefix PREFIX] [--source DIR]

Exit codes: 0 built or nothing to do, 3 not built (tools missing or a build failed).
"""

from __future__ import annotations

import argparse
import hashlib
import os
from pathlib import Path
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
DIGEST_FILE = 'robodyn-interface.sha256'
#: The prefix the PyPI wheels were built in; their CMake export files name its include dirs.
WHEEL_BUILD_PYTHON = '/opt/python/cp311-cp311'
NOT_BUILT = 3


def package_dirs(source: Path) -> list[Path]:
    """Return the interface package folders under ``source`` (those with a package.xml)."""
    return sorted(p.parent for p in source.glob('*/package.xml'))


def digest(package: Path) -> str:
    """Return the sha256 of a package folder's files (names and contents) and this script."""
    sha = hashlib.sha256(Path(__file__).read_bytes())
    for path in sorted(p for p in package.rglob('*') if p.is_file()):
        sha.update(str(path.relative_to(package)).encode() + b'\0' + path.read_bytes())
    return sha.hexdigest()


def importable(name: str) -> bool:
    """Tell whether ``<name>.msg`` imports in a fresh interpreter of this environment."""
    result = subprocess.run([sys.executable, '-c', f'import {name}.msg'],
                            capture_output=True, check=False)
    return result.returncode == 0


def missing_tools() -> list[str]:
    """Name what a build needs and this machine lacks (empty when everything is there)."""
    missing = []
    if not shutil.which('cmake'):
        missing.append('cmake')
    if not (shutil.which('ninja') or shutil.which('make')):
        missing.append('make or ninja')
    if not shutil.which(os.environ.get('CC', 'cc')):
        missing.append('a C compiler')
    if not shutil.which(os.environ.get('CXX', 'c++')):
        missing.append('a C++ compiler')
    if not (Path(sysconfig.get_paths()['include']) / 'Python.h').is_file():
        missing.append(f'the Python {sys.version_info.major}.{sys.version_info.minor} headers')
    return missing


def point_exports_at_this_python(prefix: Path) -> None:
    """
    Rewrite the wheels' CMake export files to name this machine's Python and numpy includes.

    The wheels were built in a container whose Python lived in WHEEL_BUILD_PYTHON; their
    ``*__rosidl_generator_pyExport.cmake`` files list its include directories, which CMake
    refuses when they do not exist. Idempotent (a reinstalled wheel is rewritten again).
    """
    import numpy
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    old_python = f'{WHEEL_BUILD_PYTHON}/include/python3.11'
    old_numpy = f'{WHEEL_BUILD_PYTHON}/lib/python3.11/site-packages/numpy/_core/include'
    for path in prefix.glob('share/*/cmake/*.cmake'):
        text = path.read_text()
        if WHEEL_BUILD_PYTHON not in text:
            continue
        path.write_text(text.replace(old_numpy, numpy_include)
                        .replace(old_python, python_include))


def build(package: Path, prefix: Path, log: Path) -> bool:
    """Configure, build and install one package into ``prefix``; the output goes to ``log``."""
    env = dict(os.environ)
    env['PATH'] = f'{prefix / "bin"}{os.pathsep}{env.get("PATH", "")}'
    env['CMAKE_PREFIX_PATH'] = str(prefix)
    env['AMENT_PREFIX_PATH'] = str(prefix)
    generator = ['-G', 'Ninja'] if shutil.which('ninja') else []
    with tempfile.TemporaryDirectory(prefix=f'robodyn-{package.name}-') as build_dir, \
            log.open('w') as out:
        steps = [
            ['cmake', '-S', str(package), '-B', build_dir, *generator,
             f'-DCMAKE_INSTALL_PREFIX={prefix}', '-DBUILD_TESTING=OFF',
             f'-DPython3_EXECUTABLE={sys.executable}'],
            ['cmake', '--build', build_dir, '--parallel', str(os.cpu_count() or 1)],
            ['cmake', '--install', build_dir],
        ]
        for step in steps:
            out.write('$ ' + ' '.join(step) + '\n')
            out.flush()
            if subprocess.run(step, stdout=out, stderr=subprocess.STDOUT, env=env,
                              check=False).returncode != 0:
                return False
    return True


def main(argv: list[str] | None = None) -> int:
    """Build what is needed; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--prefix', type=Path, default=Path(sys.prefix),
                        help='install prefix (default: this environment, %(default)s)')
    parser.add_argument('--source', type=Path, default=REPO / 'interfaces',
                        help='folder of interface packages (default: %(default)s)')
    args = parser.parse_args(argv)
    prefix = args.prefix.resolve()
    todo = []
    for package in package_dirs(args.source):
        stamp = prefix / 'share' / package.name / DIGEST_FILE
        if stamp.is_file():
            if stamp.read_text().strip() == digest(package) and importable(package.name):
                continue
        elif importable(package.name):
            continue  # provided by another install (e.g. a sourced ROS): never shadow it
        todo.append(package)
    if not todo:
        return 0
    names = ', '.join(p.name for p in todo)
    missing = missing_tools()
    if missing:
        print(f'robodyn: cannot build {names} (missing: {", ".join(missing)}): /tf and '
              'Ackermann input are off, everything else works.', file=sys.stderr)
        return NOT_BUILT
    print(f'robodyn: building {names} into {prefix} (rosidl, CMake) ...', file=sys.stderr)
    start = time.monotonic()
    point_exports_at_this_python(prefix)
    logs = prefix / 'interfaces-build'
    logs.mkdir(exist_ok=True)
    failed = []
    for package in todo:
        log = logs / f'{package.name}.log'
        if build(package, prefix, log) and importable(package.name):
            (prefix / 'share' / package.name / DIGEST_FILE).write_text(digest(package) + '\n')
        else:
            failed.append(f'{package.name} (see {log})')
    if failed:
        print(f'robodyn: building {", ".join(failed)} failed: /tf and Ackermann input are off '
              'where they need it, everything else works.', file=sys.stderr)
        return NOT_BUILT
    print(f'robodyn: built {names} in {time.monotonic() - start:.0f} s.', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
