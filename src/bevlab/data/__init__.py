"""Datasets: on-disk encodings, adapters, sequence sampling, label fractions, datamodules."""
