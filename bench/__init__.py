"""Benchmarks, run by ``pastel bench <name>``; each prints JSON."""
