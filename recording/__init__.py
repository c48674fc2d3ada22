"""The raw recording format as a library: vocabulary, JSON Schemas, writer, reader and check.

One MCAP file per trial (``docs/recording-format.md``). This package is a bottom layer: the
synthetic rig (``sim.human``), the stages and the tests all use it, and it imports nothing of the
project but :mod:`artifacts`.
"""
