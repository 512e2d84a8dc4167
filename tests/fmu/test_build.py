"""The build command: compile, package, skip when up to date, report errors."""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import fmu
from fmu import build as fmu_build
from tests.fmu_helpers import fmu_path

ROOT = Path(__file__).resolve().parents[2]
FMI2_FUNCTIONS = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance
SetupExperiment EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger
GetBoolean GetString SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate
FreeFMUstate SerializedFMUstateSize SerializeFMUstate DeSerializeFMUstate
GetDirectionalDerivative EnterEventMode NewDiscreteStates EnterContinuousTimeMode
CompletedIntegratorStep SetTime SetContinuousStates GetDerivatives GetEventIndicators
GetContinuousStates GetNominalsOfContinuousStates SetRealInputDerivatives
GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus GetIntegerStatus
GetBooleanStatus GetStringStatus""".split()
PLATFORM = {2: "linux64", 3: "x86_64-linux"}


def fmi3_functions() -> list[str]:
    """Every function the FMI 3.0 standard's header declares."""
    header = (fmu_build.fmi_header_dir(3) / "fmi3Functions.h").read_text()
    return re.findall(r"^FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", header, re.M)


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "cosim.commands.cli", "build-fmu", *args], cwd=ROOT,
                          capture_output=True, text=True, env=env)


@pytest.mark.parametrize("version, folder", [(2, "fmu"), (3, "fmu3")])
def test_default_build_is_cached(version, folder):
    path = fmu.build_fmu(fmi_version=version)
    assert path == ROOT / "build" / folder / "Quadcopter.fmu" == fmu_path(version)
    mtime = path.stat().st_mtime_ns
    assert fmu.build_fmu(fmi_version=version) == path and path.stat().st_mtime_ns == mtime
    # Quadcopter.fmu.sha256 is the FMU's own hash, in sha256sum's format
    digest, name = (path.parent / "Quadcopter.fmu.sha256").read_text().split()
    assert name == "Quadcopter.fmu"
    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    assert (path.parent / "Quadcopter.fmu.build-inputs").is_file()


def test_a_changed_fmu_is_rebuilt(tmp_path):
    path = fmu.build_fmu(tmp_path)
    good = path.read_bytes()
    path.write_bytes(good[:-10])  # truncated: no longer the file the build wrote
    assert fmu.build_fmu(tmp_path) == path and path.read_bytes() == good


@pytest.mark.parametrize("version", [2, 3])
def test_cli_builds_into_out_dir_and_prints_the_path(tmp_path, version):
    result = cli("--out", str(tmp_path / "here"), "--fmi-version", str(version))
    assert result.returncode == 0, result.stderr
    path = Path(result.stdout.strip())
    assert path == tmp_path / "here" / "Quadcopter.fmu" and path.is_file()
    assert validate_fmu(str(path)) == []
    assert read_model_description(str(path)).fmiVersion == f"{version}.0"
    assert [p.name for p in path.parent.iterdir() if p.name.startswith(".build-")] == []


def test_cli_fmi_version_3_default_folder_and_bad_version(tmp_path):
    result = cli("--fmi-version", "3")
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()) == ROOT / "build" / "fmu3" / "Quadcopter.fmu"
    result = cli("--fmi-version", "4", "--out", str(tmp_path))
    assert result.returncode == 2 and "--fmi-version: invalid choice: 4" in result.stderr
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(fmu.BuildError, match="FMI version 1 is not supported"):
        fmu.build_fmu(tmp_path, fmi_version=1)


@pytest.mark.parametrize("version", [2, 3])
def test_archive_contents_and_exported_symbols(tmp_path, version):
    with zipfile.ZipFile(fmu_path(version)) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path)
    layer = fmu_build.VERSIONS[version]
    expected = {"modelDescription.xml", f"binaries/{PLATFORM[version]}/Quadcopter.so",
                "documentation/index.html",
                *(f"sources/{n}" for n in fmu_build.COMMON_SOURCES + layer.c_sources + layer.headers)}
    if version == 3:
        expected.add("sources/buildDescription.xml")
    assert names == expected  # and no file of the other version
    library = tmp_path / "binaries" / PLATFORM[version] / "Quadcopter.so"
    nm = subprocess.run(["nm", "-D", "--defined-only", str(library)],
                        capture_output=True, text=True, check=True).stdout
    exported = sorted(line.split()[-1] for line in nm.splitlines() if line.strip())
    if version == 2:
        assert exported == sorted("fmi2" + f for f in FMI2_FUNCTIONS)
    else:
        assert len(fmi3_functions()) > 70 and exported == sorted(fmi3_functions())


def listed_sources(unzipped: Path, version: int) -> list[str]:
    """The C files the FMU's own description lists: <SourceFiles> (FMI 2.0) or
    sources/buildDescription.xml (FMI 3.0)."""
    md = read_model_description(str(unzipped))
    assert len(md.buildConfigurations) == 1, version
    return [f for s in md.buildConfigurations[0].sourceFileSets for f in s.sourceFiles]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
@pytest.mark.parametrize("version", [2, 3])
def test_sources_in_the_fmu_rebuild_it_alone(tmp_path, version):
    """sources/ is complete and the description lists what to compile: the
    binary rebuilds from the listed files with no other file."""
    with zipfile.ZipFile(fmu_path(version)) as zf:
        zf.extractall(tmp_path)
    library = tmp_path / "binaries" / PLATFORM[version] / "Quadcopter.so"
    library.unlink()
    sources = tmp_path / "sources"
    files = listed_sources(tmp_path, version)
    assert files == list(fmu_build.VERSIONS[version].c_sources)
    subprocess.run(["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
                    f"-I{sources}", *(str(sources / f) for f in files),
                    "-o", str(library), "-lm"], check=True)
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in tmp_path.rglob("*"):
            if p.is_file() and p != rebuilt:
                zf.write(p, p.relative_to(tmp_path).as_posix())
    a = simulate_fmu(str(rebuilt), stop_time=0.5, start_values={"Omega1": 700.0})
    b = simulate_fmu(str(fmu_path(version)), stop_time=0.5, start_values={"Omega1": 700.0})
    assert (a == b).all()


def test_missing_compiler_is_a_clear_error(tmp_path):
    env = dict(os.environ, CC="/nonexistent/cc")
    result = cli("--out", str(tmp_path), env=env)
    assert result.returncode == 1
    assert "the C compiler CC='/nonexistent/cc' was not found" in result.stderr
    assert not (tmp_path / "Quadcopter.fmu").exists()


def test_a_compiler_without_lto_builds_the_same_plant(monkeypatch, tmp_path):
    """A compiler that refuses -flto (clang on Linux without its LTO plugin):
    built without it, and the plant computes the same bits."""
    cc = tmp_path / "cc-no-lto"
    cc.write_text("#!/bin/sh\nfor a in \"$@\"; do [ \"$a\" = -flto ] && "
                  "{ echo 'no LTO plugin' >&2; exit 1; }; done\nexec cc \"$@\"\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    built = fmu.build_fmu(tmp_path / "out")
    a = simulate_fmu(str(built), stop_time=0.5, start_values={"Omega1": 700.0})
    b = simulate_fmu(str(fmu_path()), stop_time=0.5, start_values={"Omega1": 700.0})
    assert (a == b).all()


def test_python_m_fmu_build_refuses_an_empty_out(tmp_path):
    """``python -m fmu.build --out ''`` (Path('') would be the working folder)."""
    result = subprocess.run([sys.executable, "-m", "fmu.build", "--out", ""], cwd=tmp_path,
                            env=dict(os.environ, PYTHONPATH=str(Path(fmu.__file__).parents[1])),
                            capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().endswith("argument '--out': is empty; give the name of a "
                                          "folder (got '')")
    assert list(tmp_path.iterdir()) == []


def test_missing_fmi_headers_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(fmu_build.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(fmu.BuildError, match="fmpy is not installed"):
        fmu.build_fmu(tmp_path)


def test_compile_error_is_reported(monkeypatch, tmp_path):
    monkeypatch.setattr(fmu_build, "CFLAGS", fmu_build.CFLAGS + ("-DQUADCOPTER_BROKEN=",
                                                                  "-include", "/nonexistent.h"))
    with pytest.raises(fmu.BuildError, match="compiling the FMU failed"):
        fmu.build_fmu(tmp_path)
    assert not (tmp_path / "Quadcopter.fmu").exists()
    assert list(tmp_path.iterdir()) == []  # no temporary folder left behind


def test_concurrent_builds_never_expose_a_partial_fmu(tmp_path):
    runs = [subprocess.Popen([sys.executable, "-m", "cosim.commands.cli", "build-fmu", "--out",
                              str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
            for _ in range(4)]
    outputs = [r.communicate()[0].strip() for r in runs]
    assert [r.returncode for r in runs] == [0] * 4
    assert set(outputs) == {str(tmp_path / "Quadcopter.fmu")}
    assert validate_fmu(outputs[0]) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Quadcopter.fmu", "Quadcopter.fmu.build-inputs",
                                                          "Quadcopter.fmu.sha256"]


def test_value_references_api():
    vr = fmu.value_references()
    assert vr["x"] == 0 and vr["Omega1"] == 24 and vr["U1"] == 32 and vr["psi_dot_0"] == 60
    assert fmu.start_values()["m"] == 1.5


def test_cli_sanitize_flag_builds_an_instrumented_binary(tmp_path):
    result = cli("--sanitize", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    with zipfile.ZipFile(result.stdout.strip()) as zf:
        zf.extract("binaries/linux64/Quadcopter.so", tmp_path)
    nm = subprocess.run(["nm", "-D", str(tmp_path / "binaries/linux64/Quadcopter.so")],
                        capture_output=True, text=True, check=True).stdout
    assert "__asan_" in nm and "__ubsan_" in nm


# ---- the build's checks of the machine (platform, FMI headers, compiler) ----

@pytest.mark.parametrize("system, folder", [("Linux", ("linux64", ".so")),
                                            ("Darwin", ("darwin64", ".dylib"))])
def test_platform_folder(monkeypatch, system, folder):
    monkeypatch.setattr(fmu_build.platform, "system", lambda: system)
    assert fmu_build.platform_folder() == folder


def test_an_unsupported_platform_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(fmu_build.platform, "system", lambda: "Windows")
    with pytest.raises(fmu.BuildError, match=r"building the FMU on Windows is not supported "
                                             r"\(Linux or macOS only\)"):
        fmu_build.platform_folder()


def test_missing_headers_are_named(monkeypatch):
    import dataclasses
    v2 = fmu_build.VERSIONS[2]
    monkeypatch.setitem(fmu_build.VERSIONS, 2,
                        dataclasses.replace(v2, headers=v2.headers + ("fmi2Nothing.h",)))
    with pytest.raises(fmu.BuildError, match=r"FMI 2.0 headers \['fmi2Nothing.h'\] not found in "):
        fmu_build.fmi_header_dir()


def test_the_compiler_is_cc_or_the_first_of_cc_and_gcc(monkeypatch):
    found = {"cc": None, "gcc": "/usr/bin/gcc", "mycc": "/opt/mycc"}
    monkeypatch.setattr(fmu_build.shutil, "which", lambda name: found.get(name))
    monkeypatch.delenv("CC", raising=False)
    assert fmu_build.find_compiler() == "/usr/bin/gcc"
    monkeypatch.setenv("CC", "mycc")
    assert fmu_build.find_compiler() == "/opt/mycc"
    monkeypatch.delenv("CC")
    found["gcc"] = None
    with pytest.raises(fmu.BuildError, match=r"no C compiler found \(install gcc or set CC\)"):
        fmu_build.find_compiler()


def test_python_m_fmu_build(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fmu.build", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == str(tmp_path / "Quadcopter.fmu")
