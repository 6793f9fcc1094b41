"""The repository must be self-contained: no file may name the developers' sibling folder
(the one next to the checkout that a user's clone does not have). Everything the code,
the tests and the docs need lives in the repository (`data/`, `docs/paper.md`).

The files checked are those git lists (tracked, plus untracked files that are not
ignored, i.e. what the next commit can add); outside a git checkout, the tree is walked
instead, skipping build and tool folders. Binary and undecodable files, and Cargo.lock,
are skipped. The patterns are built by concatenation so that this file does not contain
them itself. The word on its own ("a shared library", "-shared") is fine.
"""

import os
import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

_NAME = "sha" + "red"
PATTERNS = [
    # the folder as a path component: "<name>/..." not preceded by a name character
    re.compile(r"(?<![A-Za-z0-9_.-])" + _NAME + "/"),
    # the folder relative to the checkout: "../<name>"
    re.compile(r"\.\./" + _NAME),
    # the folder as one component of a path join: os.path.join(..., "<name>"), p / "<name>"
    re.compile(r"(?<![A-Za-z0-9_.-])[\"']" + _NAME + r"[\"']"),
]

SKIP_FILES = {"Cargo.lock"}
SKIP_DIRS = {"target", ".venv", ".git", "__pycache__", ".pytest_cache", "out"}


def _git_files(root):
    """Paths (relative) git lists under `root`, or None if `root` is not a checkout."""
    try:
        top = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--show-toplevel"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
        if Path(top).resolve() != Path(root).resolve():
            return None
        out = subprocess.run(
            ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            capture_output=True, check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return sorted({p for p in out.decode("utf-8", "surrogateescape").split("\0") if p})


def _walked_files(root):
    files = []
    for d, dirs, names in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x not in SKIP_DIRS)
        for n in sorted(names):
            files.append(os.path.relpath(os.path.join(d, n), root))
    return files


def candidate_files(root):
    files = _git_files(root)
    return _walked_files(root) if files is None else files


def offending_lines(root, files):
    """`file:line: text` for every line of a text file that names the sibling folder."""
    hits = []
    for rel in files:
        if Path(rel).name in SKIP_FILES:
            continue
        path = Path(root) / rel
        if not path.is_file():  # deleted in the work tree, or a submodule
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        for no, line in enumerate(text.splitlines(), start=1):
            if any(p.search(line) for p in PATTERNS):
                hits.append(f"{rel}:{no}: {line.strip()}")
    return hits


def test_no_file_names_the_sibling_folder():
    files = candidate_files(REPO)
    assert len(files) > 20, f"found only {len(files)} files to check under {REPO}"
    hits = offending_lines(REPO, files)
    assert not hits, "files name the sibling folder (move what they need into the repository):\n" + "\n".join(hits)


def test_the_check_sees_a_planted_reference(tmp_path):
    bad = {
        "a.md": "see `" + _NAME + "/data/README.md`\n",
        "b.rs": '    .join("../../../' + _NAME + '/data/x.csv");\n',
        "c.py": 'X = REPO.parent / "' + _NAME + '"\n',
        "d.py": 'X = os.path.join(ROOT, "..", "' + _NAME + '", "data")\n',
        "e.txt": "relative: .." + "/" + _NAME + "\n",
    }
    good = {
        "f.rs": "// loading a " + _NAME + " library runs its initialisers\n"
                '.args(["-' + _NAME + '", "-fPIC"])\n',
        "g.py": "my_" + _NAME + "/x, " + _NAME + "_state/y, lib" + _NAME + "/z\n",
        "Cargo.lock": "../" + _NAME + "/ is skipped here\n",
        "h.bin": "\0../" + _NAME + "/\n",
    }
    for name, text in {**bad, **good}.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    hits = offending_lines(tmp_path, _walked_files(tmp_path))
    assert sorted(h.split(":")[0] for h in hits) == sorted(bad), hits
    assert all(h.split(":")[1] == "1" for h in hits), hits
