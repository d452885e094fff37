"""The commands: one module per `grounded` subcommand, each with `register(subparsers)`;
their shared options and exit codes (`options`, `usage`) and the run folders a command
claims (`run_folder`).

The top room below `executor.cli`: it may import every other room (`tests/test_layering.py`).
"""
