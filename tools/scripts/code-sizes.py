#!/usr/bin/env python3
"""The longest functions and the largest files of the runtime code.

The structure rule (issue 14): in services/ and shared/, no non-test function
is over 80 lines and no file over 800 non-test lines. This prints the worst
offenders so anyone can check, and exits 1 when a limit is broken.

    tools/scripts/code-sizes.py [--top N] [--fn-limit 80] [--file-limit 800] [DIR...]

Test code is left out: files named tests.rs or under tests/, benches/, and
every item under `#[cfg(test)]`. Lines are counted as written (comments and
blank lines included), from the `fn` line to its closing brace.
"""
import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"[^\"]*\"\s+)?fn\s+(\w+)")


def strip_strings(line):
    """The line without string/char literals and // comments (for brace counting)."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//", 1)[0]


def block_end(lines, start):
    """Index of the line that closes the block opened at or after `start`."""
    depth, opened = 0, False
    for i in range(start, len(lines)):
        code = strip_strings(lines[i])
        for ch in code:
            if ch == "{":
                depth, opened = depth + 1, True
            elif ch == "}":
                depth -= 1
        if opened and depth <= 0:
            return i
        if not opened and code.rstrip().endswith(";"):
            return i  # a declaration without a body
    return len(lines) - 1


def test_lines(lines):
    """The set of line indices inside `#[cfg(test)]` items."""
    inside = set()
    for i, line in enumerate(lines):
        if line.strip().startswith("#[cfg(test)]"):
            end = block_end(lines, i + 1)
            inside.update(range(i, end + 1))
    return inside


def measure(path):
    lines = path.read_text().splitlines()
    skip = test_lines(lines)
    fns = []
    for i, line in enumerate(lines):
        if i in skip:
            continue
        m = FN.match(line)
        if m:
            end = block_end(lines, i)
            fns.append((end - i + 1, m.group(7), i + 1))
    return len(lines) - len(skip), fns


def is_test_file(path):
    parts = path.relative_to(ROOT).parts
    return path.name == "tests.rs" or "tests" in parts[:-1] or "benches" in parts[:-1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="*", default=["services", "shared"])
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--fn-limit", type=int, default=80)
    ap.add_argument("--file-limit", type=int, default=800)
    args = ap.parse_args()

    files, fns = [], []
    for d in args.dirs:
        for path in sorted((ROOT / d).rglob("*.rs")):
            if "target" in path.parts or is_test_file(path):
                continue
            n, f = measure(path)
            rel = path.relative_to(ROOT)
            files.append((n, str(rel)))
            fns += [(lines, f"{rel}:{line} {name}") for lines, name, line in f]

    files.sort(reverse=True)
    fns.sort(reverse=True)
    print(f"largest files (non-test lines; limit {args.file_limit}):")
    for n, name in files[: args.top]:
        print(f"  {n:5}  {name}{'  <- over' if n > args.file_limit else ''}")
    print(f"longest functions (lines; limit {args.fn_limit}):")
    for n, name in fns[: args.top]:
        print(f"  {n:5}  {name}{'  <- over' if n > args.fn_limit else ''}")
    over_files = sum(n > args.file_limit for n, _ in files)
    over_fns = sum(n > args.fn_limit for n, _ in fns)
    print(f"{over_files} files over {args.file_limit} lines, {over_fns} functions over {args.fn_limit} lines")
    return 1 if over_files or over_fns else 0


if __name__ == "__main__":
    sys.exit(main())
