"""Micro-benchmarks: ``python -m bench.train_step`` (GAN training) and ``python -m bench.sample``.

Both build what they need from random-but-valid inputs (no data set, no trained model
required), print progress to stderr and one JSON object as the last line of stdout.
"""
