"""The runner: Algorithm 2, compare, presets, run directory, report, CLI.

The only package that knows all others; nothing imports it.
"""
