"""Writes a multi-platform FMU: an archive `twolink package` wrote, plus binaries.

    python3 dist/merge_binaries.py LINUX64_FMU BINARIES_DIR OUT_FMU

Every entry of LINUX64_FMU is copied unchanged (modelDescription.xml, documentation,
resources and binaries/linux64 keep their bytes), then for each model identifier that has
a `binaries/linux64/<id>.so` in it, every `BINARIES_DIR/<platform>/<id>.<ext>` is added as
`binaries/<platform>/<id>.<ext>`. The linux64 binary is also written to
`BINARIES_DIR/linux64/<id>.so`, so that folder holds every platform's binary. The new
archive is written next to OUT_FMU first and renamed over it, so a failure leaves no
partial archive.
"""

import os
import sys
import zipfile
from pathlib import Path, PurePosixPath

LIBRARY_EXTENSIONS = (".so", ".dll", ".dylib")
# A fixed timestamp: the same binaries give the same archive.
ENTRY_TIME = (1980, 1, 1, 0, 0, 0)


def merge(linux64_fmu: Path, binaries: Path, out: Path) -> list[str]:
    with zipfile.ZipFile(linux64_fmu) as source:
        entries = [(info, source.read(info)) for info in source.infolist()]
    names = {info.filename for info, _ in entries}
    identifiers = []
    for info, data in entries:
        path = PurePosixPath(info.filename)
        if path.parent == PurePosixPath("binaries/linux64") and path.suffix == ".so":
            identifiers.append(path.stem)
            (binaries / "linux64").mkdir(parents=True, exist_ok=True)
            (binaries / "linux64" / path.name).write_bytes(data)
    if not identifiers:
        raise SystemExit(f"{linux64_fmu}: no binaries/linux64/<id>.so in the archive")

    added = []
    for platform in sorted(p.name for p in binaries.iterdir() if p.is_dir()):
        if platform == "linux64":
            continue
        for identifier in identifiers:
            for extension in LIBRARY_EXTENSIONS:
                binary = binaries / platform / (identifier + extension)
                name = f"binaries/{platform}/{identifier}{extension}"
                if binary.is_file():
                    if name in names:
                        raise SystemExit(f"{linux64_fmu} already holds {name}")
                    added.append((name, binary.read_bytes()))

    tmp = out.with_name(out.name + ".tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(tmp, "w") as archive:
        for info, data in entries:
            archive.writestr(info, data)
        for name, data in added:
            info = zipfile.ZipInfo(name, ENTRY_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o755 << 16
            archive.writestr(info, data)
    os.replace(tmp, out)
    return [name for name, _ in added]


def main(argv: list[str]) -> int:
    if len(argv) != 4:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    linux64_fmu, binaries, out = (Path(a) for a in argv[1:])
    if not linux64_fmu.is_file():
        print(f"merge_binaries: {linux64_fmu} does not exist (run `twolink package`)", file=sys.stderr)
        return 1
    added = merge(linux64_fmu, binaries, out)
    print(f"wrote {out} (+ {', '.join(added)})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
