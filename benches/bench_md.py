"""What the benchmark scripts share: the machine line of their tables, the repository's
paths, and replacing one `## ` section of BENCHMARKS.md with a freshly measured one."""

import os
import platform
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
BENCHMARKS = ROOT / "BENCHMARKS.md"


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine():
    """One line naming the machine and its load now (the tables are only comparable
    within one run: on a shared VM the same command varies from run to run)."""
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    return (f"{cpu_model()}, {platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, load average {load} (1 / 5 / 15 min)")


def cargo_build(*args):
    """`cargo build --release ARGS` in the repository, quietly; raises on failure."""
    subprocess.run(["cargo", "build", "--release", "--quiet", *args], cwd=ROOT, check=True)


def replace_section(section):
    """Replace the `## Title` section of BENCHMARKS.md that `section` starts with (up to
    the next `## ` heading), or append it. `section` is Markdown ending in a newline."""
    title = section.split("\n", 1)[0]
    assert title.startswith("## "), title
    text = BENCHMARKS.read_text() if BENCHMARKS.exists() else "# Benchmarks\n\n"
    pattern = re.compile(re.escape(title) + r"\n.*?(?=\n## |\Z)", re.S)
    if pattern.search(text):
        # The replacement keeps the blank line before the next heading.
        text = pattern.sub(lambda _m: section, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    BENCHMARKS.write_text(text)
