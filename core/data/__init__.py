"""Datasets: sources that turn files (or procedures) into labelled `Motion` clips."""
