"""A BlueSky plugin that flies any marl_atc policy as BlueSky conflict resolution.

BlueSky 1.1.1 users load it with ``PLUGIN LOAD MARLATC`` and select it with ``RESO MARLATC``;
``MARLATC POLICY <name or checkpoint>`` chooses the policy (a rule such as ``mvp`` or
``mvp_goalhold_inside``, or a learned checkpoint ``.pt``).  docs/bluesky.md, "The BlueSky
plugin", has the commands and the choices.

* :mod:`.mirror`: the translation, without BlueSky: BlueSky's traffic into the project's core
  (a mirror, as in BlueSky in the loop), the policy's actions out as resolution commands;
* :mod:`.reso`: the BlueSky side, the ``MARLATC`` resolution method and stack command;
* :mod:`.marlatc`: the small file BlueSky discovers (its ``init_plugin``);
* ``python -m marl_atc.bluesky_plugin``: where that file is, or a copy of it into BlueSky's
  plugins folder (:func:`plugin_file`, :func:`install`);
* :mod:`.headless`: flies a scenario file in a headless BlueSky of its own and reports the
  separation (the plugin's test uses it).
"""

from __future__ import annotations

import shutil
from pathlib import Path

__all__ = ["PLUGIN_FILE_NAME", "install", "plugin_file"]

#: The name of the file BlueSky discovers.
PLUGIN_FILE_NAME = "marlatc.py"


def plugin_file() -> Path:
    """The plugin file BlueSky loads (it holds ``init_plugin``)."""
    return Path(__file__).resolve().with_name(PLUGIN_FILE_NAME)


def install(plugins_dir: str | Path) -> Path:
    """Copy the plugin file into ``plugins_dir`` (a BlueSky work directory's ``plugins``
    folder, made if missing); returns the copy's path."""
    target = Path(plugins_dir)
    target.mkdir(parents=True, exist_ok=True)
    out = target / PLUGIN_FILE_NAME
    shutil.copyfile(plugin_file(), out)
    return out
