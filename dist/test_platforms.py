"""The multi-platform archives of dist/platforms.sh, run on every platform this machine can run.

Run by `bash dist/platforms.sh test` (which builds first). Each FMU is unzipped from
<target>/dist/<id>.fmu and run through its default experiment by dist/driver/fmi2_driver.c,
built for each platform: natively for linux64, under sid's wine for win64 and under
qemu-aarch64 for aarch64-linux (both inside the build environment, through
`dist/platforms.sh exec`). The outputs must equal linux64's within 1e-12 (plant) and
1e-9 (MPC, N.m); the linux64 driver itself must agree with fmpy's own co-simulation of
the linux64 binary. The darwin binaries are built but nothing here can run them: they
are checked as Mach-O files only.
"""

import csv
import io
import os
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu, supported_platforms
from fmpy.validation import validate_fmu

REPO = Path(__file__).resolve().parent.parent
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")).resolve()
DIST = TARGET / "dist"
ENV_DIR = Path(os.environ.get("TWOLINK_PLATFORMS_DIR", TARGET / "platforms")).resolve()
PLATFORMS_SH = REPO / "dist" / "platforms.sh"

FMUS = ["twolink_plant", "twolink_mpc"]
# FMI 2.0 folder names (2.0.4 §2.3: FMI 3.0 platform tuples for platforms 2.0 does not name).
BINARIES = {
    "linux64": ".so",
    "win64": ".dll",
    "aarch64-linux": ".so",
    "darwin64": ".dylib",
    "aarch64-darwin": ".dylib",
}
# TWOLINK_DARWIN=0: dist/platforms.sh left darwin out (the archives must not hold it).
DARWIN = os.environ.get("TWOLINK_DARWIN", "1") != "0"
if not DARWIN:
    BINARIES = {p: ext for p, ext in BINARIES.items() if "darwin" not in p}
# How each platform's driver runs here.
RUNNERS = {
    "linux64": [],
    "win64": ["bash", str(PLATFORMS_SH), "exec", "wine"],
    "aarch64-linux": ["bash", str(PLATFORMS_SH), "exec", "qemu-aarch64"],
}
DRIVERS = {
    "linux64": DIST / "driver" / "linux64" / "fmi2_driver",
    "win64": DIST / "driver" / "win64" / "fmi2_driver.exe",
    "aarch64-linux": DIST / "driver" / "aarch64-linux" / "fmi2_driver",
}
TOLERANCE = {"twolink_plant": 1e-12, "twolink_mpc": 1e-9}
# The QP's wall time: differs between two runs on one machine too.
WALL_CLOCK = {"solve_time"}
# wine's first start in a new prefix takes a while.
RUN_TIMEOUT = 600


def unzip(fmu: str, name: str, archive: Path | None = None) -> Path:
    """Unzip an archive (default: <target>/dist/<fmu>.fmu) where the build environment
    sees it too (wine, qemu)."""
    out = ENV_DIR / "run" / name
    shutil.rmtree(out, ignore_errors=True)
    with zipfile.ZipFile(archive or DIST / f"{fmu}.fmu") as zipped:
        zipped.extractall(out)
    return out


def run_driver(platform: str, unzipped: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        RUNNERS[platform] + [str(DRIVERS[platform]), str(unzipped)],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT,
        cwd=unzipped,
    )


def parse(stdout: str) -> tuple[list[str], list[list[float]]]:
    rows = list(csv.reader(io.StringIO(stdout)))
    return rows[0], [[float(x) for x in row] for row in rows[1:]]


@pytest.fixture(scope="module")
def unzipped():
    missing = [f for f in FMUS if not (DIST / f"{f}.fmu").is_file()]
    if missing:
        pytest.fail(f"{DIST} lacks {missing}: run `bash dist/platforms.sh` first")
    return {fmu: unzip(fmu, fmu) for fmu in FMUS}


@pytest.fixture(scope="module")
def outputs(unzipped):
    """(header, rows) of each FMU's default experiment on each platform that runs here."""
    results = {}
    for fmu, directory in unzipped.items():
        for platform in RUNNERS:
            run = run_driver(platform, directory)
            assert run.returncode == 0, f"{fmu} on {platform}:\n{run.stderr}"
            results[fmu, platform] = parse(run.stdout)
    return results


@pytest.mark.parametrize("fmu", FMUS)
def test_archive_is_the_linux64_archive_plus_binaries(fmu):
    with zipfile.ZipFile(TARGET / "fmu" / f"{fmu}.fmu") as linux64:
        original = {i.filename: linux64.read(i) for i in linux64.infolist()}
    with zipfile.ZipFile(DIST / f"{fmu}.fmu") as merged:
        entries = {i.filename: merged.read(i) for i in merged.infolist()}
    for name, data in original.items():
        assert entries.get(name) == data, f"{name} differs from target/fmu/{fmu}.fmu"
    added = set(entries) - set(original)
    expected = {f"binaries/{p}/{fmu}{ext}" for p, ext in BINARIES.items() if p != "linux64"}
    assert added == expected
    for platform, ext in BINARIES.items():
        name = f"binaries/{platform}/{fmu}{ext}"
        plain = DIST / "binaries" / platform / f"{fmu}{ext}"
        assert plain.read_bytes() == entries[name], f"{plain} is not the archive's {name}"


@pytest.mark.parametrize("fmu", FMUS)
def test_fmpy_validates_the_archive(fmu):
    path = str(DIST / f"{fmu}.fmu")
    assert validate_fmu(path) == []
    expected = {"linux64", "win64"} | ({"darwin64"} if DARWIN else set())
    assert set(supported_platforms(path)) == expected


@pytest.mark.parametrize("fmu", FMUS)
def test_the_linux64_driver_runs_the_fmu_as_fmpy_does(fmu, unzipped, outputs):
    header, rows = outputs[fmu, "linux64"]
    md = read_model_description(str(unzipped[fmu]))
    experiment = md.defaultExperiment
    step = float(experiment.stepSize)
    names = [n for n in header[1:] if n not in WALL_CLOCK]
    result = simulate_fmu(
        str(unzipped[fmu]),
        fmi_type="CoSimulation",
        start_time=float(experiment.startTime),
        stop_time=float(experiment.stopTime),
        step_size=step,
        output_interval=step,
        output=names,
    )
    assert len(result) == len(rows)
    for name in names:
        column = header.index(name)
        for k, row in enumerate(rows):
            assert abs(row[0] - result["time"][k]) <= 1e-12 * max(1.0, abs(row[0]))
            assert abs(row[column] - float(result[name][k])) <= TOLERANCE[fmu], (name, k)


@pytest.mark.parametrize("platform", ["win64", "aarch64-linux"])
@pytest.mark.parametrize("fmu", FMUS)
def test_outputs_equal_linux64(fmu, platform, outputs):
    reference_header, reference = outputs[fmu, "linux64"]
    header, rows = outputs[fmu, platform]
    assert header == reference_header
    assert len(rows) == len(reference) > 10
    worst = {}
    for column, name in enumerate(header):
        if name in WALL_CLOCK:
            continue
        diff = max(abs(r[column] - x[column]) for r, x in zip(reference, rows))
        worst[name] = diff
        tolerance = 0.0 if name == "time" else TOLERANCE[fmu]
        assert diff <= tolerance, f"{fmu} {name} on {platform}: {diff:.3g} from linux64"
    print(f"{fmu} on {platform}: max abs difference from linux64 per output: {worst}")
    # The runs do something: the plant swings under gravity, the MPC moves the torques.
    if fmu == "twolink_plant":
        q1 = [r[header.index("q1")] for r in rows]
        assert max(q1) - min(q1) > 0.1
    else:
        tau1 = [r[header.index("tau1")] for r in rows]
        assert max(tau1) - min(tau1) > 1.0


@pytest.mark.parametrize("platform", list(RUNNERS))
def test_the_mpc_reads_its_resources_from_the_unzipped_archive(platform, unzipped):
    without = unzip("twolink_mpc", "twolink_mpc-no-resources")
    shutil.rmtree(without / "resources")
    without.joinpath("resources").mkdir()
    run = run_driver(platform, without)
    assert run.returncode != 0
    # The FMU reads them on entering initialization and says which file it missed.
    assert "returned status 3" in run.stderr, run.stderr
    assert "model.json" in run.stderr, run.stderr
    # And with them it runs (the module's outputs), from this archive's own folder.
    assert run_driver(platform, unzipped["twolink_mpc"]).returncode == 0


def test_package_mpc_model_writes_every_platform(outputs):
    """The multi-platform tool's `package --mpc-model` puts every platform's MPC binary
    under the new model identifier; packaged with the arm's model and signal table, it
    runs on each platform as the carried MPC runs on linux64."""
    archive = ENV_DIR / "run" / "mpc_arm.fmu"
    resources = REPO / "fmu" / "mpc" / "resources"
    subprocess.run(
        [str(DIST / "twolink"), "package", "--mpc-model", str(resources / "model.json"),
         "--signals", str(resources / "interface.json"), "--model-identifier", "mpc_arm",
         "--out-fmu", str(archive)],
        check=True,
        capture_output=True,
    )
    with zipfile.ZipFile(archive) as zipped:
        binaries = {i.filename for i in zipped.infolist() if i.filename.startswith("binaries/")}
        assert binaries == {f"binaries/{p}/mpc_arm{ext}" for p, ext in BINARIES.items()}
        for platform, ext in BINARIES.items():
            carried = (DIST / "binaries" / platform / f"twolink_mpc{ext}").read_bytes()
            assert zipped.read(f"binaries/{platform}/mpc_arm{ext}") == carried, platform
    assert validate_fmu(str(archive)) == []
    unzipped = unzip("mpc_arm", "mpc_arm", archive)
    for platform in RUNNERS:
        run = run_driver(platform, unzipped)
        assert run.returncode == 0, f"mpc_arm on {platform}:\n{run.stderr}"
        header, rows = parse(run.stdout)
        reference_header, reference = outputs["twolink_mpc", "linux64"]
        assert header == reference_header and len(rows) == len(reference) > 10
        for column, name in enumerate(header):
            if name not in WALL_CLOCK:
                diff = max(abs(r[column] - x[column]) for r, x in zip(reference, rows))
                assert diff <= TOLERANCE["twolink_mpc"], f"mpc_arm {name} on {platform}: {diff:.3g}"


def exported_fmi2(symbols: str) -> set[str]:
    return {w.lstrip("_") for w in symbols.split() if w.lstrip("_").startswith("fmi2")}


def in_env(*command: str) -> str:
    run = subprocess.run(
        ["bash", str(PLATFORMS_SH), "exec", *command],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT,
        check=True,
    )
    return run.stdout


@pytest.mark.parametrize("fmu", FMUS)
def test_the_win64_dll_needs_only_system_dlls_and_exports_what_linux64_does(fmu):
    linux64 = in_env("nm", "-D", "--defined-only", str(DIST / "binaries/linux64" / f"{fmu}.so"))
    dump = in_env("x86_64-w64-mingw32-objdump", "-p", str(DIST / "binaries/win64" / f"{fmu}.dll"))
    imports = {
        line.split("DLL Name:")[1].strip().lower() for line in dump.splitlines() if "DLL Name:" in line
    }
    system = {"kernel32.dll", "ntdll.dll", "msvcrt.dll", "userenv.dll", "ws2_32.dll",
              "bcryptprimitives.dll", "advapi32.dll", "bcrypt.dll", "shell32.dll", "ole32.dll"}
    assert imports and all(i in system or i.startswith("api-ms-win-") for i in imports), imports
    export_table = dump.split("[Ordinal/Name Pointer] Table")[1].split("\n\n")[0]
    assert exported_fmi2(export_table) == exported_fmi2(linux64)


@pytest.mark.parametrize("fmu", FMUS)
def test_the_aarch64_library_exports_what_linux64_does(fmu):
    linux64 = in_env("nm", "-D", "--defined-only", str(DIST / "binaries/linux64" / f"{fmu}.so"))
    path = str(DIST / "binaries/aarch64-linux" / f"{fmu}.so")
    assert exported_fmi2(in_env("aarch64-linux-gnu-nm", "-D", "--defined-only", path)) == exported_fmi2(linux64)
    header = in_env("aarch64-linux-gnu-readelf", "-h", path)
    assert "AArch64" in header


MH_MAGIC_64 = 0xFEEDFACF
FAT_MAGIC = 0xCAFEBABE
CPU_X86_64 = 0x01000007
CPU_ARM64 = 0x0100000C
MH_DYLIB = 6


def macho_dylib_cpu(data: bytes) -> int:
    magic, cpu, _sub, filetype = struct.unpack_from("<IiiI", data)
    assert magic == MH_MAGIC_64 and filetype == MH_DYLIB
    return cpu


@pytest.mark.skipif(not DARWIN, reason="darwin not built (TWOLINK_DARWIN=0)")
@pytest.mark.parametrize("fmu", FMUS)
def test_the_darwin_binaries_are_dylibs_for_both_cpus(fmu):
    """Built, not run (nothing here runs macOS code): darwin64 is a universal dylib
    (x86_64 + arm64, what fmpy loads on Intel and Apple silicon Macs), aarch64-darwin
    the arm64 one, both exporting the FMI functions."""
    fat = (DIST / "binaries/darwin64" / f"{fmu}.dylib").read_bytes()
    magic, count = struct.unpack_from(">II", fat)
    assert magic == FAT_MAGIC and count == 2
    cpus = set()
    for i in range(count):
        cpu, _sub, offset, size, _align = struct.unpack_from(">iiIII", fat, 8 + 20 * i)
        cpus.add(macho_dylib_cpu(fat[offset : offset + size]))
    assert cpus == {CPU_X86_64, CPU_ARM64}
    thin = (DIST / "binaries/aarch64-darwin" / f"{fmu}.dylib").read_bytes()
    assert macho_dylib_cpu(thin) == CPU_ARM64
    for name in ["_fmi2Instantiate", "_fmi2DoStep", "_fmi2GetReal", "_fmi2FreeInstance"]:
        assert name.encode() + b"\0" in thin
