"""Compile the plant and package ``Quadcopter.fmu``, as FMI 2.0 or FMI 3.0.

The C sources in ``fmu/src`` (``model.c``, the shared ``fmi_common.c`` and the
version's layer ``fmi2.c`` or ``fmi3.c``) are compiled with the system C
compiler against the FMI headers shipped inside the installed fmpy package.
The FMU holds ``modelDescription.xml`` (FMI 2.0: ``fmu/modelDescription.xml``;
FMI 3.0: generated from it by :mod:`fmu.model_description`),
``binaries/<platform>/Quadcopter.<ext>``, ``sources/`` (every file needed to
rebuild it elsewhere, headers included; FMI 3.0 adds ``buildDescription.xml``)
and ``documentation/``. Beside it, ``Quadcopter.fmu.sha256`` holds the FMU's
own SHA-256 in ``sha256sum`` format (``sha256sum -c Quadcopter.fmu.sha256``
checks it) and ``Quadcopter.fmu.build-inputs`` a digest of every input of the
build (sources, headers, flags, compiler). A build is skipped when that
digest matches and the FMU still has its recorded hash; once found so, a
process does not hash again until one of those files changes (size, time
stamps). Each build
works in its own temporary directory and renames the finished FMU into place,
so that concurrent builds never expose a half-written file.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from . import model_description

MODEL_IDENTIFIER = "Quadcopter"
PACKAGE_DIR = Path(__file__).resolve().parent
SOURCE_DIR = PACKAGE_DIR / "src"
MODEL_DESCRIPTION = PACKAGE_DIR / "modelDescription.xml"
DOCUMENTATION_DIR = PACKAGE_DIR / "documentation"
#: The source checkout (editable install); for a plain install, the working directory.
PROJECT_ROOT = PACKAGE_DIR.parent if (PACKAGE_DIR.parent / "pyproject.toml").is_file() else Path.cwd()


@dataclass(frozen=True)
class FMIVersion:
    """What differs between the FMI 2.0 and FMI 3.0 builds."""

    number: int
    #: C files compiled into the binary, in order (and listed in sources/).
    c_sources: tuple[str, ...]
    #: FMI headers taken from fmpy and copied into ``sources/``.
    headers: tuple[str, ...]
    #: default output folder under ``build/``
    folder: str


VERSIONS = {
    2: FMIVersion(2, ("model.c", "fmi_common.c", "fmi2.c"),
                  ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"), "fmu"),
    3: FMIVersion(3, ("model.c", "fmi_common.c", "fmi3.c"),
                  ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"), "fmu3"),
}
#: Sources of both versions (the headers of the model and the shared layer).
COMMON_SOURCES = ("model.c", "fmi_common.c", "config.h", "fmi_model.h", "fmi_common.h")

#: ``-O3 -flto``: the RK4 of ``fmi_common.c`` inlines ``model.c``'s functions
#: (about a third of the plant's time less); ``-ffp-contract=off``: no fused
#: multiply-adds (GCC's default in ISO C, not clang's), so that every operation
#: rounds as written, on every machine: the same bits with any flags' speed.
CFLAGS = ("-std=c99", "-O3", "-flto", "-ffp-contract=off", "-fPIC", "-Wall", "-Wextra",
          "-Werror", "-fvisibility=hidden")
SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
                  "-fno-sanitize-recover=all")


class BuildError(RuntimeError):
    """The FMU could not be built (no compiler, no headers, compile error)."""


def version_spec(number: int) -> FMIVersion:
    """The build of FMI ``number`` (2 or 3); ``BuildError`` for any other."""
    if number not in VERSIONS:
        raise BuildError(f"FMI version {number!r} is not supported (2 or 3)")
    return VERSIONS[number]


def default_out_dir(sanitize: bool = False, fmi_version: int = 2) -> Path:
    """``build/fmu`` (FMI 2.0) or ``build/fmu3`` (FMI 3.0) under the project
    root, with ``-sanitize`` appended for an instrumented build."""
    return PROJECT_ROOT / "build" / (version_spec(fmi_version).folder + ("-sanitize" if sanitize else ""))


def platform_folder(fmi_version: int = 2) -> tuple[str, str]:
    """The binaries folder of this machine in FMI ``fmi_version`` (``linux64``,
    ``x86_64-linux``, ...) and its shared-library suffix."""
    system = platform.system()
    if system not in ("Linux", "Darwin"):
        raise BuildError(f"building the FMU on {system} is not supported (Linux or macOS only)")
    suffix = ".so" if system == "Linux" else ".dylib"
    if fmi_version == 2:
        bits = "64" if sys.maxsize > 2**32 else "32"
        return f"{system.lower()}{bits}", suffix
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(),
                                                         platform.machine().lower())
    return f"{machine}-{system.lower()}", suffix


def fmi_header_dir(fmi_version: int = 2) -> Path:
    """The folder of the FMI headers inside the installed fmpy package."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise BuildError("fmpy is not installed: its FMI headers are needed to build the FMU")
    folder = Path(spec.origin).parent / "c-code"
    missing = [h for h in version_spec(fmi_version).headers if not (folder / h).is_file()]
    if missing:
        raise BuildError(f"FMI {fmi_version}.0 headers {missing} not found in {folder}")
    return folder


def find_compiler() -> str:
    """``$CC`` if set, else ``cc`` or ``gcc`` from PATH."""
    chosen = os.environ.get("CC")
    if chosen:
        found = shutil.which(chosen)
        if found is None:
            raise BuildError(f"the C compiler CC={chosen!r} was not found")
        return found
    for candidate in ("cc", "gcc"):
        found = shutil.which(candidate)
        if found:
            return found
    raise BuildError("no C compiler found (install gcc or set CC)")


def _sources(version: FMIVersion) -> list[Path]:
    """The files of ``fmu/src`` that go into the FMU's ``sources/``."""
    return [SOURCE_DIR / name for name in (*COMMON_SOURCES, version.c_sources[-1])]


def _inputs(version: FMIVersion, headers: Path) -> list[Path]:
    docs = sorted(p for p in DOCUMENTATION_DIR.rglob("*") if p.is_file())
    generator = [Path(model_description.__file__)] if version.number == 3 else []
    return [MODEL_DESCRIPTION, *generator, *_sources(version), *docs,
            *(headers / h for h in version.headers)]


def _digest(files: list[Path], command: list[str]) -> str:
    h = hashlib.sha256()
    h.update("\0".join(command).encode())
    for path in files:
        h.update(b"\0" + path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


#: The builds found up to date in this process: (out_dir, compile command) ->
#: the signature of their input and output files then (:func:`_signature`).
_CHECKED: dict[tuple[str, ...], tuple] = {}


def _signature(paths: list[Path]) -> tuple | None:
    """Path, size, modification and change time (ns) of each file, None if
    one is missing: what tells, without reading them, that no file changed."""
    try:
        return tuple((str(p), s.st_size, s.st_mtime_ns, s.st_ctime_ns)
                     for p, s in ((p, p.stat()) for p in paths))
    except OSError:
        return None


def zip_add(zf: zipfile.ZipFile, content: bytes, name: str) -> None:
    """Add a file with a fixed date and mode, so that the same inputs give the
    same FMU, byte for byte (and concurrent builds agree on its hash)."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.external_attr = 0o644 << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    zf.writestr(info, content)


def _model_description(version: FMIVersion) -> bytes:
    fmi2 = MODEL_DESCRIPTION.read_bytes()
    if version.number == 2:
        return fmi2
    return model_description.fmi3_model_description(fmi2).encode("utf-8")


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _up_to_date(target: Path, checksum: Path, stamp: Path, inputs_digest: str) -> bool:
    """The FMU exists, was built from these inputs, and is the file that build wrote."""
    try:
        recorded = checksum.read_text().split()[0]
        return (stamp.read_text().strip() == inputs_digest
                and _file_sha256(target) == recorded)
    except (OSError, IndexError):
        return False


def _compile_command(version: FMIVersion, compiler: str, headers: Path, library: Path,
                     sanitize: bool) -> list[str]:
    flags = list(CFLAGS) + (list(SANITIZE_FLAGS) if sanitize else [])
    link = ["-shared"] + ([] if sanitize else ["-Wl,--no-undefined"]) * (sys.platform == "linux")
    sources = [str(SOURCE_DIR / name) for name in version.c_sources]
    return [compiler, *flags, f"-I{SOURCE_DIR}", f"-I{headers}", *sources, *link,
            "-o", str(library), "-lm"]


def _compile(command: list[str]) -> None:
    """Run the compiler (again without ``-flto`` if it refuses it: clang on
    Linux without its LTO plugin; slower, the same bits); BuildError if it fails."""
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0 and "-flto" in command:
        command = [a for a in command if a != "-flto"]
        result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError("compiling the FMU failed:\n" + " ".join(command) + "\n"
                         + result.stdout + result.stderr)


def build_fmu(out_dir: Path | None = None, sanitize: bool = False, fmi_version: int = 2) -> Path:
    """Build ``Quadcopter.fmu`` into ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : Path, optional
        Destination folder, created if needed. Default: ``build/fmu`` (FMI 2.0)
        or ``build/fmu3`` (FMI 3.0) under the project root, with ``-sanitize``
        appended when ``sanitize`` is true.
    sanitize : bool
        Compile with AddressSanitizer and UndefinedBehaviorSanitizer (for a C
        host program built with the same flags; not loadable from plain Python).
    fmi_version : int
        The FMI version, 2 (default) or 3.

    Returns
    -------
    Path
        The FMU. Nothing is compiled when it is up to date.

    Raises
    ------
    BuildError
        An FMI version other than 2 or 3, no C compiler, no fmpy headers, or
        the compilation failed.
    """
    version = version_spec(fmi_version)
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(sanitize, fmi_version)
    folder, suffix = platform_folder(fmi_version)
    headers = fmi_header_dir(fmi_version)
    compiler = find_compiler()
    target = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    checksum = out_dir / f"{MODEL_IDENTIFIER}.fmu.sha256"
    stamp = out_dir / f"{MODEL_IDENTIFIER}.fmu.build-inputs"
    files = _inputs(version, headers)
    command = _compile_command(version, compiler, headers, Path("LIB"), sanitize)
    key = (str(out_dir.resolve()), *command)
    signature = _signature([*files, target, checksum, stamp])
    if signature is not None and _CHECKED.get(key) == signature:
        return target  # no file changed since this process found the build up to date
    digest = _digest(files, command)
    if _up_to_date(target, checksum, stamp, digest):
        _CHECKED[key] = signature
        return target

    out_dir.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".build-", dir=out_dir))
    try:
        library = work / f"{MODEL_IDENTIFIER}{suffix}"
        _compile(_compile_command(version, compiler, headers, library, sanitize))
        archive = work / f"{MODEL_IDENTIFIER}.fmu"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
            zip_add(zf, _model_description(version), "modelDescription.xml")
            zip_add(zf, library.read_bytes(), f"binaries/{folder}/{MODEL_IDENTIFIER}{suffix}")
            for path in sorted(_sources(version)):
                zip_add(zf, path.read_bytes(), f"sources/{path.name}")
            for name in version.headers:
                zip_add(zf, (headers / name).read_bytes(), f"sources/{name}")
            if version.number == 3:
                description = model_description.build_description(MODEL_IDENTIFIER,
                                                                   version.c_sources)
                zip_add(zf, description.encode("utf-8"), "sources/buildDescription.xml")
            for path in sorted(DOCUMENTATION_DIR.rglob("*")):
                if path.is_file():
                    zip_add(zf, path.read_bytes(),
                         f"documentation/{path.relative_to(DOCUMENTATION_DIR)}")
        sha_tmp = work / "sha256"
        sha_tmp.write_text(f"{_file_sha256(archive)}  {target.name}\n")
        stamp_tmp = work / "stamp"
        stamp_tmp.write_text(digest + "\n")
        os.replace(archive, target)
        os.replace(sha_tmp, checksum)
        os.replace(stamp_tmp, stamp)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quadcosim build-fmu``."""
    parser.add_argument("--out", default=None, metavar="DIR",  # a str: Path("") is "."
                        help="output folder (default: build/fmu, or build/fmu3 for FMI 3.0, "
                             "under the project root)")
    parser.add_argument("--fmi-version", type=int, choices=sorted(VERSIONS), default=2,
                        help="the FMI version of the FMU (default: 2)")
    parser.add_argument("--sanitize", action="store_true",
                        help="compile with AddressSanitizer and UndefinedBehaviorSanitizer")


def _check_out_dir(out: Path) -> str | None:
    """Why ``--out`` cannot take the FMU (None: it can): a file on its path,
    or a ``Quadcopter.fmu`` there that this command did not write."""
    if not str(out).strip():
        return "is empty; give the name of a folder"
    folder = Path(os.path.abspath(out))
    first = folder
    while not os.path.lexists(first):
        first = first.parent
    if not first.is_dir():
        return f"{first} is a file, not a folder"
    if not os.access(first, os.W_OK | os.X_OK):
        return f"{first} is not writable"
    target = folder / f"{MODEL_IDENTIFIER}.fmu"
    if target.exists() and not (folder / f"{MODEL_IDENTIFIER}.fmu.build-inputs").is_file():
        return (f"{target} exists and was not written by quadcosim build-fmu (no "
                f"{MODEL_IDENTIFIER}.fmu.build-inputs beside it); it is not replaced")
    return None


def main(args: argparse.Namespace) -> int:
    """Build and print the FMU's path; exit status 1 when the build fails, 2
    when ``--out`` cannot take it."""
    problem = _check_out_dir(args.out) if args.out is not None else None
    if problem is not None:
        print(f"quadcosim build-fmu: error: argument '--out': {problem} (got '{args.out}')",
              file=sys.stderr)
        return 2
    try:
        path = build_fmu(args.out, sanitize=args.sanitize, fmi_version=args.fmi_version)
    except BuildError as error:
        print(f"quadcosim build-fmu: {error}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="python -m fmu.build", description=__doc__.splitlines()[0])
    configure(_parser)
    sys.exit(main(_parser.parse_args()))
