"""Benchmarks behind `studio bench NAME`.

Each module has `add_arguments(parser)` and `run(args) -> dict`.
"""
