"""Run the worked examples of docs/guide.md and save the picture of each.

usage: python docs/make_guide_images.py [--size 480x360] [--samples 400] [--keep DIR]

Every ``### `` example of the guide's "Worked examples" section runs in one scratch
folder, in the guide's order, block by block:

- a ```python block runs (with the folder as working directory), unless its first line
  is a comment naming a script (``# render_h5.py``): then it is saved under that name;
- a ```json block is saved under the last file name in backquotes before it
  (``(`ctw.json`)``);
- every command of a ```bash block runs: ``hybridvr ...`` through ``hybridvr.cli.main``
  (a ``render`` at a small size, to check it runs), ``[mpiexec -n N] python X.py`` as a
  process (under the venv's mpiexec when there is one, else with one process).

Then the example's first ``hybridvr render`` command renders again at ``--size`` and
``--samples`` into the picture the example shows (``![...](images/guide_KIND.png)``).
A command that fails stops the script with the example's title and the command.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
GUIDE = HERE / "guide.md"
MAX_PNG_BYTES = 300_000
CHECK = ["--size", "64x48", "--samples", "32"]  # renders that only check a command runs

BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.MULTILINE | re.DOTALL)
PICTURE = re.compile(r"!\[[^\]]*\]\((images/guide_\w+\.png)\)")
NAMED_FILE = re.compile(r"`([\w.-]+\.json)`")
SCRIPT = re.compile(r"^# ([\w.-]+\.py)\s*$")


def examples(text):
    """(title, body) of each ``### `` example of the "Worked examples" section."""
    section = text.split("## Worked examples", 1)[1].split("\n## ", 1)[0]
    parts = re.split(r"^### (.+)$", section, flags=re.MULTILINE)
    return list(zip(parts[1::2], parts[2::2]))


def commands(bash):
    """The commands of a bash block (continuation lines joined, comments dropped)."""
    joined = re.sub(r"\\\n\s*", " ", bash)
    return [words for words in (shlex.split(line, comments=True) for line in joined.splitlines()) if words]


@contextlib.contextmanager
def working_directory(path):
    previous = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(previous)


def run_hybridvr(title, args):
    from hybridvr.cli import main

    code = main(args)
    if code != 0:
        raise SystemExit(f"{title}: `hybridvr {shlex.join(args)}` exited with {code}")


def run_process(title, words):
    mpiexec = shutil.which("mpiexec") or str(Path(sys.executable).parent / "mpiexec")
    if words[0] == "mpiexec":
        rest = words[words.index("python"):]
        words = [mpiexec, *words[1:words.index("python")]] if os.path.exists(mpiexec) else []
        words += rest
    words = [sys.executable if w == "python" else w for w in words]
    run = subprocess.run(words, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    print(run.stdout, end="")
    if run.returncode != 0:
        raise SystemExit(f"{title}: `{shlex.join(words)}` exited with {run.returncode}:\n{run.stderr}")


def run_example(title, body):
    """Run the blocks of one example; return the args of its first render command."""
    first_render = None
    for match in BLOCK.finditer(body):
        language, code = match.group(1), match.group(2)
        if language == "python":
            script = SCRIPT.match(code.splitlines()[0])
            if script:
                Path(script.group(1)).write_text(code)
            else:
                exec(compile(code, f"guide.md: {title}", "exec"), {"__name__": "__guide__"})
        elif language == "json":
            names = NAMED_FILE.findall(body[:match.start()])
            if not names:
                raise SystemExit(f"{title}: a json block without a `NAME.json` before it")
            Path(names[-1]).write_text(code)
        elif language == "bash":
            for words in commands(code):
                if words[0] == "hybridvr":
                    render = words[1] == "render"
                    if render and first_render is None:
                        first_render = words[1:]
                    run_hybridvr(title, words[1:] + (CHECK if render else []))
                elif words[0] in ("python", "mpiexec"):
                    run_process(title, words)
                else:
                    raise SystemExit(f"{title}: cannot run `{shlex.join(words)}`")
    return first_render


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="480x360")
    parser.add_argument("--samples", default="400")
    parser.add_argument("--keep", metavar="DIR", help="run in DIR (kept) instead of a temporary folder")
    args = parser.parse_args(argv)
    scratch = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="hybridvr-guide-"))
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        for title, body in examples(GUIDE.read_text()):
            pictures = PICTURE.findall(body)
            print(f"--- {title}", flush=True)
            with working_directory(scratch):
                render = run_example(title, body)
                if not pictures:
                    continue
                if render is None:
                    raise SystemExit(f"{title}: shows {pictures[0]} but has no `hybridvr render` command")
                out = HERE / pictures[0]
                run_hybridvr(title, render + ["--size", args.size, "--samples", args.samples, "-o", str(out)])
            size = out.stat().st_size
            print(f"{out.relative_to(HERE.parent)}: {size:,} bytes")
            if size > MAX_PNG_BYTES:
                raise SystemExit(f"{out}: {size:,} bytes, more than {MAX_PNG_BYTES:,}; use a smaller --size")
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
