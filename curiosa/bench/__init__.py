"""Benchmarks of curiosa (``curiosa bench ...``); results go to ``bench/results``."""
