"""The console command ``safeinit``: one program, a subcommand per tool.

    safeinit choose --scene scene.json --model safeinit-v6_r4-N4-interaction_gbm
    safeinit verify results
    safeinit SUBCOMMAND --help

Each subcommand is the ``main`` of a module that also runs as ``python -m <module>``; the
arguments after the subcommand's name go to that ``main`` unchanged. A subcommand's module is
imported only when it runs, so ``safeinit choose`` pays for no other tool's imports.
"""

from __future__ import annotations

import importlib
import sys

from safeinit import __version__

#: subcommand -> (module whose ``main(argv)`` runs it, one line of what it does)
SUBCOMMANDS = {
    "choose": ("safeinit.cli.choose",
               "choose the start set of a new scene with a trained selector (prints JSON)"),
    "verify": ("safeinit.pipeline.verify",
               "check every artefact of an output folder; list or delete the damaged ones"),
    "reproduce": ("safeinit.pipeline.reproduce",
                  "compare a run's tables with expected tables, cell by cell"),
    "tables": ("safeinit.report.tables",
               "print each setting's paper-layout table beside the paper's (Markdown)"),
    "selectors": ("safeinit.evaluation.selector_tables",
                  "print the pooled selector table (Markdown)"),
    "learning-curve": ("safeinit.studies.learning_curve",
                       "print the learning-curve table (Markdown)"),
    "docs": ("safeinit.pipeline.docs_pages",
             "write (or --check) the generated documentation pages"),
    "compile-kernels": ("safeinit.pipeline.compile_kernels",
                        "compile every numba kernel once into the shared cache"),
}


def usage() -> str:
    """The top-level help: the subcommands and what each does."""
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: safeinit [-h] [--version] SUBCOMMAND [ARGS...]", "",
             "Learning safe initial states for teams of Dubins vehicles.", "",
             "subcommands (safeinit SUBCOMMAND --help for each one's flags):"]
    lines += [f"  {name:<{width}}  {what}" for name, (_, what) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Run ``safeinit SUBCOMMAND ARGS...``; returns the exit status (2 for an unknown one)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"safeinit {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"safeinit: unknown subcommand {name!r} (one of: {', '.join(SUBCOMMANDS)})",
              file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    status = module.main(rest)
    return 0 if status is None else int(status)


if __name__ == "__main__":
    sys.exit(main())
