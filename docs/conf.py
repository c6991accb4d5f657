"""Sphinx configuration of the sb3-uacer documentation (``python -m sphinx -W -b html docs docs/_build``)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

import sb3_uacer

project = "sb3-uacer"
author = "The sb3-uacer contributors"
copyright = "2026, The sb3-uacer contributors"
version = release = sb3_uacer.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
# The optional dependencies (extras) are mocked, so the docs build from a core install plus [docs].
autodoc_mock_imports = ["dm_control", "mujoco", "matplotlib", "rl_zoo3", "optuna", "shimmy", "ray"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}
# Inherited SB3 docstrings and annotations name classes that are not in this site.
nitpicky = False
suppress_warnings = ["ref.python"]

html_theme = "sphinx_rtd_theme"
html_title = "sb3-uacer"
exclude_patterns = ["_build"]
