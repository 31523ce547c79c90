"""Benchmarks run by ``cobot bench ...`` (each subcommand lives in its own module)."""
