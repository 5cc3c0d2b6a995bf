"""``python -m marl_atc.bluesky_plugin``: point BlueSky at the MARLATC plugin.

    python -m marl_atc.bluesky_plugin --print-plugin-path
    python -m marl_atc.bluesky_plugin --install ~/bluesky/plugins

BlueSky 1.1.1 looks for plugins in its work directory's ``plugins`` folder (``~/bluesky/plugins``
for a pip-installed BlueSky, or the ``--workdir`` given to it) and in its own package; its
``plugin_path`` setting is not read.  ``--install`` copies the plugin file there;
``--print-plugin-path`` prints the file (to copy or link by hand).
"""

from __future__ import annotations

import argparse
import sys

from . import install, plugin_file


def main(argv: list[str] | None = None) -> int:
    """Print the plugin file's path or install it; exit status 2 on a bad argument."""
    p = argparse.ArgumentParser(prog="python -m marl_atc.bluesky_plugin",
                                description=__doc__.split("\n\n")[0])
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--print-plugin-path", action="store_true",
                       help="print the path of the plugin file BlueSky loads")
    group.add_argument("--install", metavar="PLUGINS_DIR",
                       help="copy the plugin file into this folder (BlueSky's <workdir>/plugins)")
    args = p.parse_args(argv)
    if args.print_plugin_path:
        print(plugin_file())
        return 0
    try:
        print(f"installed {install(args.install)}")
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
