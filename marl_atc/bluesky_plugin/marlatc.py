"""MARLATC: marl_atc policies as a BlueSky conflict-resolution method (RESO MARLATC).

The file BlueSky 1.1.1 discovers in its work directory's ``plugins`` folder (copy it there
with ``python -m marl_atc.bluesky_plugin --install <workdir>/plugins``); marl_atc must be
importable by BlueSky's Python.  Load with ``PLUGIN LOAD MARLATC``, then ``RESO MARLATC`` and
``MARLATC POLICY <name or checkpoint>``.  Everything else is in ``marl_atc.bluesky_plugin``.
"""


def init_plugin():
    """BlueSky's plugin entry point: register RESO MARLATC and the MARLATC command."""
    from marl_atc.bluesky_plugin.reso import register

    register()
    config = {"plugin_name": "MARLATC", "plugin_type": "sim"}
    return config
