"""What the study scripts share at their entry: a missing input is one clear line, not a traceback.

Each script ends with `studyio.run(main)`: a file that a script needs and does not find (a sweep
directory not yet run, a run without its summary.json, a mistyped path) is reported as
`error: PATH: not found (...)` with exit status 2.
"""
import sys


def take_option(args, name, default):
    """Removes `name VALUE` from the argument list `args` and returns VALUE (`default` without it)."""
    if name not in args:
        return default
    i = args.index(name)
    value = args[i + 1]
    del args[i:i + 2]
    return value


def run(main, *args):
    """Calls main(*args); turns a missing file into one line on stderr and exit status 2."""
    try:
        main(*args)
    except FileNotFoundError as e:
        print(f"error: {e.filename}: not found (a sweep or run directory that has not run, or a mistyped path)",
              file=sys.stderr)
        sys.exit(2)
