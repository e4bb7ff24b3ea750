"""``python -m controllers.tools``: the list of tools, each run as ``python -m controllers.tools.NAME``."""

from __future__ import annotations

import argparse

from . import __doc__ as tools_doc


def main(argv: list[str] | None = None) -> None:
    """Print the tools with what each does."""
    parser = argparse.ArgumentParser(
        prog="python -m controllers.tools",
        description=tools_doc,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.parse_args(argv)
    print(tools_doc)


if __name__ == "__main__":
    main()
