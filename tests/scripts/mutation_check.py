"""Mutation check: do the tests catch the errors a user would see?

Copies the working tree (tracked and untracked, not ignored files) into a temporary
folder, installs the copy (editable, its own build folder) into a temporary virtual
environment that borrows the packages of the Python running this script (numpy, pytest,
scikit-build-core, ...), runs the tests once on the unchanged copy (they must pass), then
plants each bug of MUTATIONS below in the copy, one at a time, and runs the tests again.
A mutant is *caught* when the tests fail. The real tree is never modified.

    python tests/scripts/mutation_check.py                    # every mutant, table on stdout
    python tests/scripts/mutation_check.py --only field-of-view  # the mutants whose name contains that
    python tests/scripts/mutation_check.py --json out.json --keep /tmp/mutants
    python tests/scripts/mutation_check.py --only field-of-view --tests tests/test_sample_grid.py

A pattern that is not found exactly once in its file is an error (the table is stale),
never "caught". The exit status is 0 only when every mutant is caught.
docs/testing.md has the table and the last run's output.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: The tests run against every mutant (about two minutes on the unchanged tree): the
#: closed-form, sample-grid, infinite-value and stats checks, then the camera,
#: transfer-function and render tests.
TESTS = ("tests/test_closed_form.py", "tests/test_sample_grid.py", "tests/test_infinite_values.py", "tests/test_stats.py",
         "tests/test_camera.py", "tests/test_transfer.py", "tests/test_render.py", "tests/test_kernel_render.py",
         "tests/test_direct.py")


@dataclass(frozen=True)
class Mutation:
    name: str         # short id (the --only filter matches it)
    file: str         # path relative to the repository root
    pattern: str      # exact text, or a regular expression when regex=True; must match exactly once
    replacement: str  # what replaces the match (with regex=True, may use \1 ...)
    regex: bool = False


# One line per planted bug. A change to the code a pattern targets (the lead's compositor
# rewrite moved several) stops the check with "pattern not found": then the pattern is
# updated here, never dropped.
#
# The compositor (src/core/classify.h, composite_slice_kernel.h, composite_slice.cpp,
# composite.cpp) has two paths: float SIMD lanes (exponent x interpolated optical depth,
# one 1 - exp(-x)) and an exact double formula for the lanes next to a fully opaque table
# entry and for faded kernel samples (exact_corrected_opacity). The core opacity mutants
# are planted where both paths read (the segment exponent, the optical-depth table), and
# one in the exact path alone.
MUTATIONS = (
    # the unit distance handed to the core: composite(..., s.unit_distance, ...), or after
    # the core-boundary change of issue 12 CompositeOptions(..., unit_distance=self.unit_distance)
    Mutation("opacity-per-unit-length-x1.3", "src/hybridvr/_scheme.py",
             r"(\bs\.|=self\.)unit_distance, ", r"\1unit_distance / 1.3, ", regex=True),
    Mutation("opacity-per-unit-length-x1.3-core-exponent", "src/core/composite.cpp",
             "rays_.exponent[p] = float(frame_.dz / cos_theta / o_.unit_distance);",
             "rays_.exponent[p] = float(1.3 * frame_.dz / cos_theta / o_.unit_distance);"),
    Mutation("opacity-per-unit-length-x1.3-core-optical-depth", "src/core/classify.h",
             "float(-std::log1p(-std::max(0.0, a)))", "float(-1.3 * std::log1p(-std::max(0.0, a)))"),
    Mutation("opacity-per-unit-length-x1.3-core-exact-path", "src/core/classify.h",
             "float(-std::expm1(exponent * std::log1p(-a)))", "float(-std::expm1(1.3 * exponent * std::log1p(-a)))"),
    Mutation("field-of-view-x1.02", "src/hybridvr/camera.py",
             "tan_half=math.tan(math.radians(self.view_angle) / 2.0)", "tan_half=math.tan(math.radians(self.view_angle * 1.02) / 2.0)"),
    Mutation("kernel-fade-x0.5", "src/hybridvr/render.py",
             '"fade_weight": boundary_weight * _core', '"fade_weight": 0.5 * boundary_weight * _core'),
    Mutation("half-pixel-ray-offset-core", "src/core/frame.h",
             "double x_offset() const { return 0.5 * width - 0.5; }", "double x_offset() const { return 0.5 * width; }"),
    Mutation("half-pixel-ray-offset-viewframe", "src/hybridvr/camera.py",
             r"\(2\.0 \* \(np\.asarray\(w, dtype=np\.float64\) \+ 0\.5\)", "(2.0 * (np.asarray(w, dtype=np.float64) + 0.0)",
             regex=True),
    Mutation("colour-table-off-by-one-entry", "src/hybridvr/transfer.py",
             "ctab = _interp(np.linspace(*cdom, n), cx, crgb)", "ctab = _interp(np.linspace(*cdom, n)[np.r_[1:n, n - 1]], cx, crgb)"),
    Mutation("colour-table-off-by-one-entry-core", "src/core/classify.h",
             "color_table.entries + std::min(i, nc - 1) * color_table.stride",
             "color_table.entries + std::min(i + 1, nc - 1) * color_table.stride"),
    Mutation("opacity-table-off-by-one-entry", "src/hybridvr/transfer.py",
             "otab = _interp(np.linspace(*odom, n), ox, oa)", "otab = _interp(np.linspace(*odom, n)[np.r_[1:n, n - 1]], ox, oa)"),
    Mutation("opacity-table-off-by-one-entry-core", "src/core/classify.h",
             "opacity_table.entries[std::min(i, no - 1) * opacity_table.stride]",
             "opacity_table.entries[std::min(i + 1, no - 1) * opacity_table.stride]"),
    Mutation("slice-depth-half-slice-offset-core", "src/core/frame.h",
             "double slice_z(int s) const { return near + (s + 0.5) * dz; }", "double slice_z(int s) const { return near + (s + 1.0) * dz; }"),
    Mutation("rasterizer-slice-depth-half-slice-offset", "src/core/column.h",
             "c.z_first = f.near + 0.5 * f.dz;", "c.z_first = f.near + 1.0 * f.dz;"),
    Mutation("samples-nan-not-counted", "src/core/composite_slice_kernel.h",
             "nans -= present & nan;", "(void)0;"),
    Mutation("imbalance-over-median", "src/hybridvr/_stats.py",
             "float(work.max() / work.mean())", "float(work.max() / np.median(work))"),
    Mutation("infinite-values-not-replaced", "src/hybridvr/_sampled_fields.py",
             "    if np.isfinite(lo) and np.isfinite(hi):\n", "    if True:\n"),
)


def _source_files(root):
    """Tracked files, and the untracked (not ignored) ones under src/ and tests/ (work
    not committed yet); not other untracked folders, such as a second venv."""
    def listed(*args):
        out = subprocess.run(["git", "ls-files", "-z", *args], cwd=root, check=True, capture_output=True, text=True)
        return [name for name in out.stdout.split("\0") if name]

    names = set(listed()) | set(listed("-o", "--exclude-standard", "--", "src", "tests"))
    return sorted(name for name in names if (root / name).is_file())


def copy_tree(root, destination):
    for name in _source_files(root):
        target = destination / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, target)


def make_environment(folder, tree, build):
    """A virtual environment in `folder` whose site-packages borrows this Python's
    packages (a .pth line: their own .pth files, such as the real tree's editable
    finder, are not run), with the copy `tree` installed editable, built in `build`."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True)
    python = folder / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    borrowed = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "zz_borrowed_packages.pth").write_text("".join(p + "\n" for p in sorted(borrowed)))
    env = environment(folder)
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--ignore-installed",
                    "-e", str(tree), "-Ceditable.rebuild=true", f"-Cbuild-dir={build}"],
                   check=True, env=env, cwd=tree)
    where = subprocess.run([str(python), "-c", "import hybridvr; print(hybridvr.__file__)"], check=True,
                           capture_output=True, text=True, env=env, cwd=folder).stdout.strip().splitlines()[-1]
    if not Path(where).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"mutation_check: the environment imports hybridvr from {where}, not from the copy {tree}")
    return python


def environment(folder):
    paths = [str(folder / "bin"), str(Path(sys.executable).parent), os.environ.get("PATH", "")]
    return {**os.environ, "PATH": os.pathsep.join(paths), "VIRTUAL_ENV": str(folder), "PYTHONDONTWRITEBYTECODE": "1"}


def apply(mutation, tree):
    """Plants `mutation` in `tree`; returns the file's original text."""
    path = tree / mutation.file
    original = path.read_text()
    if mutation.regex:
        found = len(re.findall(mutation.pattern, original))
        mutated = re.sub(mutation.pattern, mutation.replacement, original)
    else:
        found = original.count(mutation.pattern)
        mutated = original.replace(mutation.pattern, mutation.replacement)
    if found != 1:
        raise LookupError(f"{mutation.name}: pattern found {found} times in {mutation.file}, expected once: "
                          f"{mutation.pattern!r}")
    path.write_text(mutated)
    return original


def builds(python, tree, env):
    """'' when the copy imports (the editable install rebuilds the C++ core first), else
    the build's last output line: a mutant that does not compile is an error, never
    'caught' by the failures it would cause."""
    run = subprocess.run([str(python), "-c", "import hybridvr, hybridvr._core"], cwd=tree, env=env,
                         capture_output=True, text=True)
    if run.returncode == 0:
        return ""
    lines = (run.stdout + run.stderr).strip().splitlines()
    return next((line for line in lines if "error" in line.lower()), lines[-1] if lines else "no output")


def run_tests(python, tree, env, tests):
    """(pytest's exit status, seconds, the failing tests' ids)."""
    start = time.monotonic()
    run = subprocess.run([str(python), "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-o", "addopts=",
                          *tests], cwd=tree, env=env, capture_output=True, text=True)
    failed = re.findall(r"^FAILED (\S+)", run.stdout, re.M) + re.findall(r"^ERROR (\S+)", run.stdout, re.M)
    if run.returncode not in (0, 1):
        sys.stderr.write(run.stdout[-3000:] + run.stderr[-3000:])
    return run.returncode, time.monotonic() - start, failed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="run only the mutants whose name contains this")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--keep", type=Path, help="work in this folder (kept) instead of a temporary one")
    parser.add_argument("--tests", nargs="+", default=TESTS, help="the test files or ids to run (default: TESTS)")
    args = parser.parse_args(argv)
    mutations = [m for m in MUTATIONS if not args.only or args.only in m.name]
    for m in mutations:  # a stale table is an error before anything is built
        text = (ROOT / m.file).read_text()
        if (len(re.findall(m.pattern, text)) if m.regex else text.count(m.pattern)) != 1:
            raise SystemExit(f"mutation_check: {m.name}: pattern not found exactly once in {m.file}: {m.pattern!r}")

    work = args.keep or Path(tempfile.mkdtemp(prefix="hybridvr-mutants-"))
    tree = work / "tree"
    if tree.exists():
        shutil.rmtree(tree)
    copy_tree(ROOT, tree)
    start = time.monotonic()
    python = make_environment(work / "venv", tree, work / "build")  # (a kept build is reused)
    env = environment(work / "venv")
    print(f"copy of {ROOT} in {tree}, installed in {work / 'venv'} ({time.monotonic() - start:.0f} s)", flush=True)
    code, seconds, failed = run_tests(python, tree, env, args.tests)
    if code != 0:
        raise SystemExit(f"mutation_check: the tests fail on the unchanged copy ({failed}); nothing to compare")
    print(f"unchanged copy: the tests pass ({seconds:.0f} s)", flush=True)

    results = []
    for m in mutations:
        original = apply(m, tree)
        try:
            broken = builds(python, tree, env)
            code, seconds, failed = (None, 0.0, []) if broken else run_tests(python, tree, env, args.tests)
        finally:
            (tree / m.file).write_text(original)
        verdict = f"error (does not build: {broken})" if broken else \
            {0: "MISSED", 1: "caught"}.get(code, f"error (pytest exit {code})")
        results.append({"name": m.name, "file": m.file, "verdict": verdict, "seconds": round(seconds, 1),
                        "first_failure": failed[0] if failed else ""})
        print(f"{m.name}: {verdict} ({seconds:.0f} s) {failed[0] if failed else ''}", flush=True)

    print("\n| mutant | file | verdict | first failing test |\n|---|---|---|---|")
    for r in results:
        print(f"| {r['name']} | {r['file']} | {r['verdict']} | {r['first_failure'] or '-'} |")
    caught = sum(r["verdict"] == "caught" for r in results)
    print(f"\n{caught} of {len(results)} mutants caught")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if caught == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
